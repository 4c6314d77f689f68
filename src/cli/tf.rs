//! `volgraph tf …`: transfer-function tools. `tf auto` fits a Gaussian
//! mixture to a volume's histogram ([`crate::autotf`]) and prints the params
//! of a `classify.lut1d` node.

use crate::autotf::{self, FitOptions};
use std::path::PathBuf;

#[derive(clap::Subcommand, Debug)]
pub enum TfCommand {
    /// Fit a Gaussian mixture to a volume's histogram (inside a mask) and print a transfer function that separates the classes (AVM paper §4.2).
    ///
    /// The output goes under a `classify.lut1d` node's `[node.params]`:
    /// `tf`, `window_center` and `window_width`, after `#` comments listing
    /// each class (weight, mean, sigma) and the thresholds between them.
    Auto {
        /// The volume file (or DICOM folder); its first frame is fitted.
        volume: PathBuf,
        /// Only voxels whose world position falls where this mask is above half its maximum (any grid).
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Number of classes, 2 to 4; the lowest is transparent.
        #[arg(long, default_value_t = 3)]
        classes: usize,
    },
}

pub fn run(command: TfCommand) -> Result<(), String> {
    match command {
        TfCommand::Auto { volume, mask, classes } => {
            // Check the class count before loading anything large.
            if !(2..=4).contains(&classes) {
                return Err(format!("--classes {classes}: {}", autotf::AutoTfError::ClassCount(classes)));
            }
            let v = crate::volume::load(&volume).map_err(|e| e.to_string())?;
            let m = match &mask {
                Some(p) => Some(crate::volume::load(p).map_err(|e| e.to_string())?),
                None => None,
            };
            let values = autotf::mask_values(&v, m.as_ref()).map_err(|e| e.to_string())?;
            let gmm = autotf::fit(&values, classes, &FitOptions::default()).map_err(|e| format!("{}: {e}", volume.display()))?;
            print!("{}", autotf::to_toml(&autotf::derive_tf(&gmm)));
            Ok(())
        }
    }
}

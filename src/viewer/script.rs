//! Scripted interactions for measuring the viewer (`volgraph view …
//! --screenshot OUT --script drag`): once the case has loaded and settled,
//! the script plays one interaction for a number of frames — as input
//! events (a drag, Shift + move over the 3D view) or as the model edits a
//! widget makes (a slider's parameter, a structural edit) — while every
//! frame's UI-thread time is recorded: the wall time from one frame's start
//! to the next, which holds all the UI thread does for a frame (the panels,
//! the 3D view's paint callback, presenting). Its percentiles are printed
//! before the screenshot is taken.

use std::time::Instant;

/// The interaction a script plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Interaction {
    /// Left drag across the 3D view (orbit).
    Drag,
    /// The first transfer function's opacity swept back and forth, as its slider does.
    Slider,
    /// The composite node's kind cycled through front-to-back, MIP, MinIP
    /// and average: each a new structure (compiled and built off the UI thread).
    Structural,
    /// Shift + move over the 3D view: a pick per move.
    ShiftMove,
}

/// A script being played, and what it measured.
#[derive(Debug, Clone)]
pub struct Script {
    pub interaction: Interaction,
    /// Frames to play it for.
    pub frames: u32,
    played: u32,
    last_start: Option<Instant>,
    /// UI-thread milliseconds of each frame played.
    pub frame_ms: Vec<f64>,
}

impl Script {
    pub fn new(interaction: Interaction, frames: u32) -> Script {
        Script { interaction, frames: frames.max(2), played: 0, last_start: None, frame_ms: Vec::new() }
    }

    /// Whether every frame has been played.
    pub fn done(&self) -> bool {
        self.played >= self.frames
    }

    /// Called at the start of each frame while playing: returns the frame's
    /// index in the script, after recording the time since the last start.
    pub fn frame_started(&mut self) -> u32 {
        let now = Instant::now();
        if let Some(t) = self.last_start {
            self.frame_ms.push(now.duration_since(t).as_secs_f64() * 1000.0);
        }
        self.last_start = Some(now);
        let k = self.played;
        self.played += 1;
        k
    }

    /// The input events of frame `k` over a 3D view at `rect`.
    pub fn events(&self, k: u32, rect: egui::Rect) -> Vec<egui::Event> {
        let c = rect.center();
        // A slow circle around the centre: every frame moves.
        let at = |k: u32| {
            let a = k as f32 * 0.2;
            c + egui::vec2(a.cos(), a.sin()) * rect.height().min(rect.width()) * 0.2
        };
        let button = |pos, pressed| egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        };
        match self.interaction {
            Interaction::Drag if k == 0 => vec![egui::Event::PointerMoved(at(0)), button(at(0), true)],
            Interaction::Drag if k + 1 >= self.frames => vec![button(at(k), false)],
            Interaction::Drag => vec![egui::Event::PointerMoved(at(k))],
            Interaction::ShiftMove if k == 0 => {
                vec![egui::Event::ModifiersChanged(egui::Modifiers::SHIFT), egui::Event::PointerMoved(at(0))]
            }
            Interaction::ShiftMove if k + 1 >= self.frames => vec![egui::Event::ModifiersChanged(egui::Modifiers::NONE)],
            Interaction::ShiftMove => vec![egui::Event::PointerMoved(at(k))],
            Interaction::Slider | Interaction::Structural => Vec::new(),
        }
    }

    /// "p50 …, p95 …, max … ms over N frames" of the frames played.
    pub fn summary(&self) -> String {
        let mut v = self.frame_ms.clone();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
        format!(
            "UI-thread time per frame, {:?}: p50 {:.1} ms, p95 {:.1} ms, max {:.1} ms over {} frames",
            self.interaction,
            at(0.5),
            at(0.95),
            v.last().copied().unwrap_or(0.0),
            v.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_the_recorded_frames() {
        let mut s = Script::new(Interaction::Drag, 3);
        s.frame_ms = (1..=100).map(f64::from).collect();
        assert_eq!(s.summary(), "UI-thread time per frame, Drag: p50 51.0 ms, p95 95.0 ms, max 100.0 ms over 100 frames");
        // A drag presses on its first frame and releases on its last.
        let r = egui::Rect::from_min_size(egui::pos2(0.0, 0.0), egui::vec2(100.0, 100.0));
        assert!(matches!(s.events(0, r)[1], egui::Event::PointerButton { pressed: true, .. }));
        assert!(matches!(s.events(2, r)[0], egui::Event::PointerButton { pressed: false, .. }));
    }
}

//! The `Frame` uniform: camera, image size, sampling settings and every
//! volume slot's geometry, as plain data ([`FrameData`]) and as the bytes of
//! the prelude's `struct Frame` ([`FrameHeader`] followed by one
//! [`VolumeInfo`] per slot; both `#[repr(C)]`, their offsets tested against
//! naga's layout of the prelude).

use super::camera::{CameraMatrices, camera_matrices};
use crate::compile::plan::Plan;
use crate::graph::{Camera, Projection, Scene, SceneGraph, StepUnit};
use crate::volume::Volume;
use bytemuck::{Pod, Zeroable};
use glam::{DVec4, Mat4, Vec3};

/// Hard cap on samples per ray: a guard against hangs, far above any real ray.
pub const MAX_SAMPLES_CAP: u32 = crate::limits::MAX_SAMPLES_PER_RAY;

#[derive(Debug, Clone, PartialEq)]
pub struct VolumeGeom {
    pub voxel_from_world: Mat4,
    pub dims: [u32; 3],
    pub frames: u32,
    pub range: (f32, f32),
    /// How the slot's texels map to real values (`value = texel·x + y`, see
    /// [`super::texels`]); the renderer sets it from the texture it binds.
    pub decode: [f32; 2],
}

/// Everything in the `Frame` uniform.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameData {
    pub world_from_clip: Mat4,
    /// Inverse of projection × the view's rotation: clip space to world
    /// offsets from the eye. Rays are unprojected with it (see [`camera_ray`]).
    pub eye_from_clip: Mat4,
    pub eye: Vec3,
    pub orthographic: bool,
    pub forward: Vec3,
    pub light: Vec3,
    pub size: [u32; 2],
    pub background: [f32; 4],
    pub step_mm: f32,
    pub opacity_unit: f32,
    pub max_samples: u32,
    /// Samples at a + (k + jitter(pixel))·step instead of a + (k + ½)·step.
    pub jitter: bool,
    /// Empty-space skipping on (where the shader has it).
    pub skip: bool,
    pub volumes: Vec<VolumeGeom>,
}

/// Camera matrices, sampling distance and volume geometry for one frame.
pub fn frame_data(g: &SceneGraph, plan: &Plan, volumes: &[&Volume], size: [u32; 2]) -> FrameData {
    let _ = plan;
    frame_data_with(&g.camera, &g.scene, volumes, size)
}

/// [`frame_data`] for any camera and scene settings (a pass's capture view).
pub fn frame_data_with(cam: &Camera, scene: &Scene, volumes: &[&Volume], size: [u32; 2]) -> FrameData {
    let eye = Vec3::from(cam.eye);
    let CameraMatrices { forward, world_from_clip, eye_from_clip, .. } = camera_matrices(cam, size);

    let mut min_spacing = f32::INFINITY;
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let geoms: Vec<VolumeGeom> = volumes
        .iter()
        .map(|v| {
            for s in v.spacing {
                if s > 0.0 {
                    min_spacing = min_spacing.min(s);
                }
            }
            for corner in 0..8 {
                let ijk = DVec4::new(
                    if corner & 1 == 0 { -0.5 } else { v.dims[0] as f64 - 0.5 },
                    if corner & 2 == 0 { -0.5 } else { v.dims[1] as f64 - 0.5 },
                    if corner & 4 == 0 { -0.5 } else { v.dims[2] as f64 - 0.5 },
                    1.0,
                );
                let w = (v.affine * ijk).truncate().as_vec3();
                lo = lo.min(w);
                hi = hi.max(w);
            }
            VolumeGeom {
                voxel_from_world: v.world_to_voxel().as_mat4(),
                dims: [v.dims[0] as u32, v.dims[1] as u32, v.dims[2] as u32],
                frames: v.frames as u32,
                range: v.value_range(),
                decode: super::texels::REAL_VALUES,
            }
        })
        .collect();
    if !min_spacing.is_finite() {
        min_spacing = 1.0;
    }
    let step_mm = match scene.step_unit {
        StepUnit::Mm => scene.step,
        StepUnit::Voxel => scene.step * min_spacing,
    };
    let diag = if hi.x >= lo.x { (hi - lo).length() } else { 1.0 };
    // Generous: registration may scale a volume; the loop ends at the interval anyway.
    let max_samples = ((8.0 * diag + 2000.0) / step_mm).ceil().clamp(1.0, MAX_SAMPLES_CAP as f32) as u32;
    FrameData {
        world_from_clip,
        eye_from_clip,
        eye,
        orthographic: cam.projection == Projection::Orthographic,
        forward,
        light: Vec3::from(scene.light).normalize_or_zero(),
        size,
        background: scene.background,
        step_mm,
        opacity_unit: scene.opacity_unit,
        max_samples,
        jitter: scene.jitter,
        skip: scene.skip,
        volumes: geoms,
    }
}

/// `struct VolumeInfo` of the prelude, byte for byte: one per volume slot.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct VolumeInfo {
    /// Inverse of the file affine (voxel index ← world mm), column-major.
    pub voxel_from_world: [[f32; 4]; 4],
    /// i, j, k extents; w: frames.
    pub dims: [f32; 4],
    /// x: smallest value, y: largest; z, w: the texel decode (value = texel·z + w).
    pub range: [f32; 4],
}

/// The fixed part of the prelude's `struct Frame`, byte for byte: every
/// member before its `volumes` array.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FrameHeader {
    /// Inverse of projection × view rotation: clip → world offset from the eye.
    pub eye_from_clip: [[f32; 4]; 4],
    /// xyz: the eye (world mm); w: 0 perspective, 1 orthographic.
    pub eye: [f32; 4],
    /// The unit viewing direction.
    pub forward: [f32; 4],
    /// xyz: the unit direction towards a fixed light.
    pub light: [f32; 4],
    /// Width, height, 1/width, 1/height (pixels).
    pub size: [f32; 4],
    /// Straight RGBA.
    pub background: [f32; 4],
    /// x: sample distance (mm); y: opacity reference length (mm); z: samples per ray at most.
    pub step: [f32; 4],
    /// x: 1 to jitter the samples per pixel ([`super::pixel_jitter`]); y: 1 to skip
    /// empty space; z, w: 0 (unused).
    pub options: [f32; 4],
}

/// Bytes of the `Frame` uniform for `volumes` slots (a shader declares at least one).
pub fn frame_size(volumes: usize) -> u64 {
    (std::mem::size_of::<FrameHeader>() + std::mem::size_of::<VolumeInfo>() * volumes.max(1)) as u64
}

impl FrameData {
    /// The fixed part of the uniform.
    pub fn header(&self) -> FrameHeader {
        let (w, h) = (self.size[0] as f32, self.size[1] as f32);
        FrameHeader {
            eye_from_clip: self.eye_from_clip.to_cols_array_2d(),
            eye: self.eye.extend(if self.orthographic { 1.0 } else { 0.0 }).to_array(),
            forward: self.forward.extend(0.0).to_array(),
            light: self.light.extend(0.0).to_array(),
            size: [w, h, 1.0 / w, 1.0 / h],
            background: self.background,
            step: [self.step_mm, self.opacity_unit, self.max_samples as f32, 0.0],
            options: [f32::from(u8::from(self.jitter)), f32::from(u8::from(self.skip)), 0.0, 0.0],
        }
    }

    /// One record per volume slot (a zeroed one when there are none: the
    /// shader's array has at least one element).
    pub fn volume_infos(&self) -> Vec<VolumeInfo> {
        let mut infos: Vec<VolumeInfo> = self
            .volumes
            .iter()
            .map(|v| VolumeInfo {
                voxel_from_world: v.voxel_from_world.to_cols_array_2d(),
                dims: [v.dims[0] as f32, v.dims[1] as f32, v.dims[2] as f32, v.frames as f32],
                range: [v.range.0, v.range.1, v.decode[0], v.decode[1]],
            })
            .collect();
        if infos.is_empty() {
            infos.push(VolumeInfo::zeroed());
        }
        infos
    }
}

/// The `Frame` uniform's bytes ([`frame_size`] of them).
pub fn frame_bytes(f: &FrameData) -> Vec<u8> {
    let mut out = bytemuck::bytes_of(&f.header()).to_vec();
    out.extend_from_slice(bytemuck::cast_slice(&f.volume_infos()));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (member name, byte offset) of the prelude's struct `name`, and its size, as naga lays it out.
    fn naga_layout(name: &str) -> (Vec<(String, usize)>, usize) {
        use crate::registry::contract::{PRELUDE, globals};
        let text = format!("const NV: u32 = 3u;\n{}{PRELUDE}\n", globals(3));
        let module = naga::front::wgsl::parse_str(&text).expect("the prelude parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let (handle, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).expect("struct in the prelude");
        let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{name} is not a struct") };
        let members = members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize)).collect();
        assert_eq!(layouter[handle].size as usize, *span as usize);
        (members, *span as usize)
    }

    #[test]
    fn frame_structs_match_the_prelude_layout() {
        use std::mem::{offset_of, size_of};
        let (frame, frame_span) = naga_layout("Frame");
        let ours = [
            ("eye_from_clip", offset_of!(FrameHeader, eye_from_clip)),
            ("eye", offset_of!(FrameHeader, eye)),
            ("forward", offset_of!(FrameHeader, forward)),
            ("light", offset_of!(FrameHeader, light)),
            ("size", offset_of!(FrameHeader, size)),
            ("background", offset_of!(FrameHeader, background)),
            ("step", offset_of!(FrameHeader, step)),
            ("options", offset_of!(FrameHeader, options)),
            ("volumes", size_of::<FrameHeader>()),
        ];
        let ours: Vec<(String, usize)> = ours.iter().map(|(n, o)| (n.to_string(), *o)).collect();
        assert_eq!(frame, ours, "FrameHeader's fields, then the volumes array, sit where naga puts Frame's members");
        let (info, info_span) = naga_layout("VolumeInfo");
        let ours = [
            ("voxel_from_world".to_string(), offset_of!(VolumeInfo, voxel_from_world)),
            ("dims".to_string(), offset_of!(VolumeInfo, dims)),
            ("range".to_string(), offset_of!(VolumeInfo, range)),
        ];
        assert_eq!(info, ours);
        assert_eq!(info_span, size_of::<VolumeInfo>());
        assert_eq!(frame_span as u64, frame_size(3), "3 volume slots");
    }
}

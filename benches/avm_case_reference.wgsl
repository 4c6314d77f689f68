// Hand-written ray caster for graphs/avm_case.toml: the reference the composed
// shader is benchmarked against (`VOLGRAPH_BENCH_AGAINST=benches/avm_case_reference.wgsl
// volgraph bench graphs/avm_case.toml`, and tests/bench_against.rs).
//
// Written for exactly this case, as one would by hand: one fragment shader,
// the three chains, the linear combine and the front-to-back composite
// inlined. It binds the SAME resources with the SAME layouts as the generated
// shader (frame, params, lut_atlas; vol0 = T1, vol1 = brain mask,
// vol2 = arteries, vol3 = veins, the plan's slot order; grad0, grad2, grad3
// the precomputed gradients of the shaded volumes), so it runs on the
// bind groups `Renderer::prepare` made, and it reads every parameter from the
// `params` uniform: nothing of the graph's values is baked in, only its
// structure. If the plan's uniform layout changes, update `Params` below.
//
// What it does differently from the generated code (same image):
// - per ray: the clip planes' normals, the Phong light and half vectors, the
//   gradient matrices and the opacity-correction exponent are computed once;
// - per ray, each chain's box ∩ kept half-space gives a t range (widened by a
//   step, the exact per-sample tests still decide), so samples before the
//   first and after the last range are skipped without sampling anything;
// - per sample, the clip test comes before any texture fetch (the generated
//   code fetches the value and the mask first), the mask is fetched only
//   where the T1 is inside its box and kept;
// - the value's 2×2×2 cell is reused by the gradient, which fetches only the
//   24 further voxels (32 fetches for value + gradient instead of 56), and
//   the gradient is skipped on the cut face (the cut normal replaces it) and
//   where the classified opacity is 0;
// - the combine is a running sum, and the composite is skipped when the
//   combined opacity is 0.
// Sample positions (t accumulated step by step) and the arithmetic are kept
// as in the generated shader so the images agree to a couple of 1/255.

const NV: u32 = 4u;

// PCG's integer hash, as in the prelude (the pixel's jitter).
fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}
const LUT_WIDTH: u32 = 256u;

struct VolumeInfo {
    voxel_from_world: mat4x4f,
    dims: vec4f,
    range: vec4f,
}

struct Frame {
    eye_from_clip: mat4x4f,
    eye: vec4f,
    forward: vec4f,
    light: vec4f,
    size: vec4f,
    background: vec4f,
    step: vec4f, // x: sample distance (mm); y: opacity reference length (mm); z: max samples per ray
    options: vec4f, // x: 1 = jitter the samples per pixel; y: 1 = skip empty space
    volumes: array<VolumeInfo, NV>,
}

// The plan's uniform layout (`volgraph compile graphs/avm_case.toml`).
struct n1_Params { interpolation: u32, }
struct n2_Params { interpolation: u32, }
struct n3_Params { interpolation: u32, }
struct n4_Params { interpolation: u32, }
struct n5_Params { normal: vec3f, point: vec3f, }
struct n6_Params { pos: vec3f, }
struct Clip_Params { flip: u32, offset: f32, }
struct n11_Params {
    opacity_inside: f32,
    opacity_outside: f32,
    threshold: f32,
    window_center: f32,
    window_width: f32,
    lut_inside: u32,
    lut_outside: u32,
}
struct Phong_Params { ambient: f32, diffuse: f32, gradient: u32, light: u32, shininess: f32, specular: f32, }
struct Lut_Params { opacity: f32, window_center: f32, window_width: f32, lut: u32, }
struct Focus_Params { falloff: u32, min_opacity: f32, min_saturation: f32, radius: f32, width: f32, }
struct n40_Params { weights: vec4f, }
struct n41_Params { ert: f32, }
struct Params {
    @align(16) @size(16) n1: n1_Params,
    @align(16) @size(16) n2: n2_Params,
    @align(16) @size(16) n3: n3_Params,
    @align(16) @size(16) n4: n4_Params,
    @align(16) @size(32) n5: n5_Params,
    @align(16) @size(16) n6: n6_Params,
    @align(16) @size(16) n10: Clip_Params,
    @align(16) @size(32) n11: n11_Params,
    @align(16) @size(32) n12: Phong_Params,
    @align(16) @size(16) n20: Clip_Params,
    @align(16) @size(16) n21: Lut_Params,
    @align(16) @size(32) n22: Phong_Params,
    @align(16) @size(32) n23: Focus_Params,
    @align(16) @size(16) n30: Clip_Params,
    @align(16) @size(16) n31: Lut_Params,
    @align(16) @size(32) n32: Phong_Params,
    @align(16) @size(32) n33: Focus_Params,
    @align(16) @size(16) n40: n40_Params,
    @align(16) @size(16) n41: n41_Params,
}

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var lut_atlas: texture_2d<f32>;
// Empty-space skipping: per chain (T1, arteries, veins), each 4³ brick's
// chessboard distance to the nearest brick it may be visible in (0: may be).
@group(0) @binding(3) var<storage, read> skip_grid: array<u32>;
@group(1) @binding(0) var vol0: texture_3d<f32>; // T1
@group(1) @binding(1) var vol1: texture_3d<f32>; // brain mask
@group(1) @binding(2) var vol2: texture_3d<f32>; // arteries
@group(1) @binding(3) var vol3: texture_3d<f32>; // veins
// Precomputed gradients (shade.phong `gradient = "precomputed"`; 1×1×1 stand-ins otherwise).
@group(2) @binding(0) var grad0: texture_3d<f32>;
@group(2) @binding(2) var grad2: texture_3d<f32>;
@group(2) @binding(3) var grad3: texture_3d<f32>;

const BIG: f32 = 3.4e38;

fn fetch(tex: texture_3d<f32>, i: vec3i, hi: vec3i) -> f32 {
    return textureLoad(tex, clamp(i, vec3i(0), hi), 0).x;
}

fn tri(c000: f32, c100: f32, c010: f32, c110: f32, c001: f32, c101: f32, c011: f32, c111: f32, f: vec3f) -> f32 {
    let x00 = mix(c000, c100, f.x);
    let x10 = mix(c010, c110, f.x);
    let x01 = mix(c001, c101, f.x);
    let x11 = mix(c011, c111, f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

// The 2×2×2 cell at i, index x + 2y + 4z.
fn cell(tex: texture_3d<f32>, i: vec3i, hi: vec3i) -> array<f32, 8> {
    return array<f32, 8>(
        fetch(tex, i, hi),
        fetch(tex, i + vec3i(1, 0, 0), hi),
        fetch(tex, i + vec3i(0, 1, 0), hi),
        fetch(tex, i + vec3i(1, 1, 0), hi),
        fetch(tex, i + vec3i(0, 0, 1), hi),
        fetch(tex, i + vec3i(1, 0, 1), hi),
        fetch(tex, i + vec3i(0, 1, 1), hi),
        fetch(tex, i + vec3i(1, 1, 1), hi),
    );
}

fn tri_cell(c: array<f32, 8>, f: vec3f) -> f32 {
    return tri(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], f);
}

// Central differences of the trilinear field at ±1 voxel (voxel-index units),
// from the cell `c` at i and the 24 voxels around it.
fn gradient(tex: texture_3d<f32>, i: vec3i, f: vec3f, hi: vec3i, c: array<f32, 8>) -> vec3f {
    let xm00 = fetch(tex, i + vec3i(-1, 0, 0), hi);
    let xm10 = fetch(tex, i + vec3i(-1, 1, 0), hi);
    let xm01 = fetch(tex, i + vec3i(-1, 0, 1), hi);
    let xm11 = fetch(tex, i + vec3i(-1, 1, 1), hi);
    let xp00 = fetch(tex, i + vec3i(2, 0, 0), hi);
    let xp10 = fetch(tex, i + vec3i(2, 1, 0), hi);
    let xp01 = fetch(tex, i + vec3i(2, 0, 1), hi);
    let xp11 = fetch(tex, i + vec3i(2, 1, 1), hi);
    let ym00 = fetch(tex, i + vec3i(0, -1, 0), hi);
    let ym10 = fetch(tex, i + vec3i(1, -1, 0), hi);
    let ym01 = fetch(tex, i + vec3i(0, -1, 1), hi);
    let ym11 = fetch(tex, i + vec3i(1, -1, 1), hi);
    let yp00 = fetch(tex, i + vec3i(0, 2, 0), hi);
    let yp10 = fetch(tex, i + vec3i(1, 2, 0), hi);
    let yp01 = fetch(tex, i + vec3i(0, 2, 1), hi);
    let yp11 = fetch(tex, i + vec3i(1, 2, 1), hi);
    let zm00 = fetch(tex, i + vec3i(0, 0, -1), hi);
    let zm10 = fetch(tex, i + vec3i(1, 0, -1), hi);
    let zm01 = fetch(tex, i + vec3i(0, 1, -1), hi);
    let zm11 = fetch(tex, i + vec3i(1, 1, -1), hi);
    let zp00 = fetch(tex, i + vec3i(0, 0, 2), hi);
    let zp10 = fetch(tex, i + vec3i(1, 0, 2), hi);
    let zp01 = fetch(tex, i + vec3i(0, 1, 2), hi);
    let zp11 = fetch(tex, i + vec3i(1, 1, 2), hi);
    let dx = tri(c[1], xp00, c[3], xp10, c[5], xp01, c[7], xp11, f) - tri(xm00, c[0], xm10, c[2], xm01, c[4], xm11, c[6], f);
    let dy = tri(c[2], c[3], yp00, yp10, c[6], c[7], yp01, yp11, f) - tri(ym00, ym10, c[0], c[1], ym01, ym11, c[4], c[5], f);
    let dz = tri(c[4], c[5], c[6], c[7], zp00, zp10, zp01, zp11, f) - tri(zm00, zm10, zm01, zm11, c[0], c[1], c[2], c[3], f);
    return 0.5 * vec3f(dx, dy, dz);
}

// Trilinear interpolation of a precomputed gradient texture (voxel-index units).
fn gradient_tex(tex: texture_3d<f32>, i: vec3i, f: vec3f) -> vec3f {
    let hi = vec3i(textureDimensions(tex)) - vec3i(1);
    var acc = vec3f(0.0);
    for (var corner = 0u; corner < 8u; corner++) {
        let o = vec3i(i32(corner & 1u), i32((corner >> 1u) & 1u), i32((corner >> 2u) & 1u));
        let w = mix(1.0 - f, f, vec3f(o));
        acc += w.x * w.y * w.z * textureLoad(tex, clamp(i + o, vec3i(0), hi), 0).xyz;
    }
    return acc;
}

fn lut(row: u32, x: f32) -> vec4f {
    let u = clamp(x, 0.0, 1.0) * f32(LUT_WIDTH - 1u);
    let i0 = min(u32(floor(u)), LUT_WIDTH - 1u);
    let i1 = min(i0 + 1u, LUT_WIDTH - 1u);
    return mix(textureLoad(lut_atlas, vec2u(i0, row), 0), textureLoad(lut_atlas, vec2u(i1, row), 0), u - f32(i0));
}

fn window01(value: f32, center: f32, width: f32) -> f32 {
    return clamp((value - center) / max(width, 1e-20) + 0.5, 0.0, 1.0);
}

fn ray_box(origin: vec3f, dir: vec3f, hi: vec3f) -> vec2f {
    let inv = 1.0 / dir;
    let ta = (vec3f(-0.5) - origin) * inv;
    let tb = (hi - origin) * inv;
    let tmin = min(ta, tb);
    let tmax = max(ta, tb);
    return vec2f(max(max(tmin.x, tmin.y), tmin.z), min(min(tmax.x, tmax.y), tmax.z));
}

fn in_box(v: vec3f, hi: vec3f) -> bool {
    return all(v >= vec3f(-0.5)) && all(v <= hi);
}

// A clip plane of the master plane: xyz the unit normal (flipped if asked),
// w the signed offset; keep where dot(pos - point, n) - w <= 0.
fn clip_plane(p: Clip_Params, normal: vec3f, len: f32) -> vec4f {
    let n = normal / len;
    let flip = p.flip == 1u;
    return vec4f(select(n, -n, flip), select(p.offset, -p.offset, flip));
}

// The t range where a chain may contribute: its box b ∩ the kept half-space
// (d(t) = d_origin + t * dn <= 0), widened by one step on each side; the
// per-sample tests are exact, this only skips samples that cannot contribute.
fn kept(b: vec2f, d_origin: f32, dn: f32, has_plane: bool, step: f32) -> vec2f {
    if (b.x > b.y) {
        return vec2f(BIG, -BIG);
    }
    var r = b;
    if (has_plane) {
        if (dn > 0.0) {
            r.y = min(r.y, -d_origin / dn);
        } else if (dn < 0.0) {
            r.x = max(r.x, -d_origin / dn);
        } else if (d_origin > step) {
            return vec2f(BIG, -BIG);
        }
    }
    return vec2f(r.x - step, r.y + step);
}

fn phong(c: vec4f, normal: vec3f, view_dir: vec3f, l: vec3f, h: vec3f, p: Phong_Params) -> vec4f {
    if (dot(normal, normal) < 0.25) {
        return c;
    }
    let n = select(-normal, normal, dot(normal, view_dir) >= 0.0);
    let diff = max(dot(n, l), 0.0);
    let spec = pow(max(dot(n, h), 0.0), p.shininess);
    let rgb = c.rgb * (p.ambient + p.diffuse * diff) + vec3f(p.specular * spec);
    return vec4f(min(rgb, vec3f(1.0)), c.a);
}

fn focus(c: vec4f, dist: f32, p: Focus_Params) -> vec4f {
    let d = max(dist - p.radius, 0.0) / p.width;
    var f = 1.0;
    if (p.falloff == 0u) {
        f = clamp(1.0 - d, 0.0, 1.0);
    } else if (p.falloff == 1u) {
        f = 1.0 - smoothstep(0.0, 1.0, d);
    } else {
        f = exp(-0.5 * d * d);
    }
    let grey = vec3f(dot(c.rgb, vec3f(0.2126, 0.7152, 0.0722)));
    let rgb = mix(grey, c.rgb, mix(p.min_saturation, 1.0, f));
    return vec4f(rgb, c.a * mix(p.min_opacity, 1.0, f));
}

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 0.0, 1.0);
}

// Up to which t chain c's samples are all transparent from t (t itself
// where the sample at t may be visible): the brick grid's empty cube around
// the sample's brick, left where the ray exits it.
fn empty_until(c: u32, o: vec3f, d: vec3f, t: f32, box: vec2f, dims: vec3f) -> f32 {
    if (t < box.x) { return box.x; }
    if (t > box.y) { return BIG; }
    let v = o + t * d;
    if (any(v < vec3f(-0.5)) || any(v > dims - vec3f(0.5))) { return t; }
    let bricks = (vec3u(dims) + vec3u(3u)) / 4u;
    let b = min(vec3u(max(floor(v * 0.25), vec3f(0.0))), bricks - vec3u(1u));
    let i = b.x + bricks.x * (b.y + bricks.y * b.z);
    let dist = (skip_grid[skip_grid[c] + i / 4u] >> (8u * (i % 4u))) & 255u;
    if (dist == 0u) { return t; }
    let r = f32(dist - 1u);
    let lo = (vec3f(b) - vec3f(r)) * 4.0;
    let hi = (vec3f(b) + vec3f(r + 1.0)) * 4.0;
    let exit = select(vec3f(BIG), max((lo - o) / d, (hi - o) / d), abs(d) > vec3f(1e-20));
    return min(exit.x, min(exit.y, exit.z));
}

@fragment
fn fs_main(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    // ---- per ray ----
    let ndc = vec2f(frag.x * frame.size.z * 2.0 - 1.0, 1.0 - frag.y * frame.size.w * 2.0);
    // Unprojected at the near plane as an offset from the eye (perspective).
    let near = frame.eye_from_clip * vec4f(ndc, 0.0, 1.0);
    let p0 = near.xyz / near.w;
    let origin = frame.eye.xyz + p0;
    let dir = normalize(p0);
    let view_dir = -dir;
    let step = frame.step.x;
    let bg = frame.background;

    // Voxel-space rays: T1, mask, arteries, veins.
    let m0 = frame.volumes[0].voxel_from_world;
    let m1 = frame.volumes[1].voxel_from_world;
    let m2 = frame.volumes[2].voxel_from_world;
    let m3 = frame.volumes[3].voxel_from_world;
    let o0 = (m0 * vec4f(origin, 1.0)).xyz;
    let d0 = (m0 * vec4f(dir, 0.0)).xyz;
    let o1 = (m1 * vec4f(origin, 1.0)).xyz;
    let d1 = (m1 * vec4f(dir, 0.0)).xyz;
    let o2 = (m2 * vec4f(origin, 1.0)).xyz;
    let d2 = (m2 * vec4f(dir, 0.0)).xyz;
    let o3 = (m3 * vec4f(origin, 1.0)).xyz;
    let d3 = (m3 * vec4f(dir, 0.0)).xyz;
    let hi0 = frame.volumes[0].dims.xyz - vec3f(0.5);
    let hi1 = frame.volumes[1].dims.xyz - vec3f(0.5);
    let hi2 = frame.volumes[2].dims.xyz - vec3f(0.5);
    let hi3 = frame.volumes[3].dims.xyz - vec3f(0.5);
    let lim0 = vec3i(frame.volumes[0].dims.xyz) - vec3i(1);
    let lim1 = vec3i(frame.volumes[1].dims.xyz) - vec3i(1);
    let lim2 = vec3i(frame.volumes[2].dims.xyz) - vec3i(1);
    let lim3 = vec3i(frame.volumes[3].dims.xyz) - vec3i(1);
    // Texel decodes (value = texel * z + w): the textures are native width.
    let dec0 = frame.volumes[0].range.zw;
    let dec1 = frame.volumes[1].range.zw;
    let dec2 = frame.volumes[2].range.zw;
    let dec3 = frame.volumes[3].range.zw;
    let b0 = ray_box(o0, d0, hi0);
    let b2 = ray_box(o2, d2, hi2);
    let b3 = ray_box(o3, d3, hi3);
    var tmin = BIG;
    var tmax = -BIG;
    if (b0.x <= b0.y) { tmin = min(tmin, b0.x); tmax = max(tmax, b0.y); }
    if (b2.x <= b2.y) { tmin = min(tmin, b2.x); tmax = max(tmax, b2.y); }
    if (b3.x <= b3.y) { tmin = min(tmin, b3.x); tmax = max(tmax, b3.y); }
    let ta = max(tmin, 0.0);
    if (!(tmax > ta)) {
        return vec4f(bg.rgb * bg.a, bg.a);
    }

    // The master plane and the three clip planes parallel to it.
    let plane_point = params.n5.point;
    let plane_len = length(params.n5.normal);
    let has_plane = plane_len >= 1e-9;
    let cp0 = clip_plane(params.n10, params.n5.normal, plane_len);
    let cp2 = clip_plane(params.n20, params.n5.normal, plane_len);
    let cp3 = clip_plane(params.n30, params.n5.normal, plane_len);
    let rel = origin - plane_point;
    let r0 = kept(b0, dot(rel, cp0.xyz) - cp0.w, dot(dir, cp0.xyz), has_plane, step);
    let r2 = kept(b2, dot(rel, cp2.xyz) - cp2.w, dot(dir, cp2.xyz), has_plane, step);
    let r3 = kept(b3, dot(rel, cp3.xyz) - cp3.w, dot(dir, cp3.xyz), has_plane, step);
    let ert = params.n41.ert;
    // ert <= 0 stops after the first sample, whatever it holds: no skipping then.
    let t_first = select(-BIG, min(r0.x, min(r2.x, r3.x)), ert > 0.0);
    let t_end = min(tmax, max(r0.y, max(r2.y, r3.y)));

    // Shading and gradient set-up per chain.
    let fixed_light = normalize(frame.light.xyz);
    let l0 = select(view_dir, fixed_light, params.n12.light == 1u);
    let l2 = select(view_dir, fixed_light, params.n22.light == 1u);
    let l3 = select(view_dir, fixed_light, params.n32.light == 1u);
    let h0 = normalize(l0 + view_dir);
    let h2 = normalize(l2 + view_dir);
    let h3 = normalize(l3 + view_dir);
    let g0 = transpose(mat3x3f(m0[0].xyz, m0[1].xyz, m0[2].xyz));
    let g2 = transpose(mat3x3f(m2[0].xyz, m2[1].xyz, m2[2].xyz));
    let g3 = transpose(mat3x3f(m3[0].xyz, m3[1].xyz, m3[2].xyz));
    let focus_pos = params.n6.pos;
    let w = params.n40.weights;
    let opacity_exp = step / frame.step.y;
    let max_samples = u32(frame.step.z);

    // ---- march ----
    var acc = vec4f(0.0);
    // The generated shader's sample offset: ½, or the pixel's jitter.
    var jit = 0.5;
    if (frame.options.x > 0.5) {
        let p = vec2u(frag.xy);
        jit = f32(pcg_hash(p.x + pcg_hash(p.y)) >> 8u) * (1.0 / 16777216.0);
    }
    // Samples at ta + (k + jit)·step, as in the generated shader.
    var k = 0u;
    var t = ta + jit * step;
    var index = 0u;
    // Empty space before the first chain's range: advance exactly as the
    // sampling loop would, without sampling.
    loop {
        if (t >= t_first || t > tmax || index >= max_samples) { break; }
        k += 1u;
        t = ta + (f32(k) + jit) * step;
        index += 1u;
    }
    var fdist = -1.0; // distance to the focus point, computed on first use per sample
    loop {
        // Jump over bricks empty in all three chains (scene.skip).
        if (frame.options.y > 0.5) {
            loop {
                if (t > t_end || index >= max_samples) { break; }
                let until = min(
                    empty_until(0u, o0, d0, t, b0, frame.volumes[0].dims.xyz),
                    min(empty_until(1u, o2, d2, t, b2, frame.volumes[2].dims.xyz), empty_until(2u, o3, d3, t, b3, frame.volumes[3].dims.xyz)),
                );
                if (until <= t) { break; }
                let kn = max(u32(min(ceil((until - ta) / step - jit), 4194304.0)), k + 1u);
                index += kn - k;
                k = kn;
                t = ta + (f32(k) + jit) * step;
            }
        }
        if (t > t_end || index >= max_samples) { break; }
        let pos = origin + t * dir;
        var rgb = vec3f(0.0);
        var alpha = 0.0;
        fdist = -1.0;

        // T1, cut by plane 10, classified by the brain mask (11), Phong (12).
        if (t >= r0.x && t <= r0.y) {
            let v = o0 + t * d0;
            let d = dot(pos - plane_point, cp0.xyz) - cp0.w;
            if (in_box(v, hi0) && (!has_plane || d <= 0.0)) {
                let cut = has_plane && -d < step;
                let xv = o1 + t * d1;
                var mask = 0.0;
                if (in_box(xv, hi1)) {
                    if (params.n2.interpolation == 1u) {
                        mask = fetch(vol1, vec3i(floor(xv + vec3f(0.5))), lim1);
                    } else {
                        let xb = floor(xv);
                        mask = tri_cell(cell(vol1, vec3i(xb), lim1), xv - xb);
                    }
                    mask = mask * dec1.x + dec1.y;
                }
                let vb = floor(v);
                let f = v - vb;
                let i = vec3i(vb);
                let nearest = params.n1.interpolation == 1u;
                var c: array<f32, 8>;
                var value: f32;
                if (nearest) {
                    value = fetch(vol0, vec3i(floor(v + vec3f(0.5))), lim0);
                } else {
                    c = cell(vol0, i, lim0);
                    value = tri_cell(c, f);
                }
                value = value * dec0.x + dec0.y;
                let p = params.n11;
                let x = window01(value, p.window_center, p.window_width);
                var col: vec4f;
                if (mask > p.threshold) {
                    let l = lut(p.lut_inside, x);
                    col = vec4f(l.rgb, l.a * p.opacity_inside);
                } else {
                    let l = lut(p.lut_outside, x);
                    col = vec4f(l.rgb, l.a * p.opacity_outside);
                }
                if (col.a > 0.0) {
                    var n = cp0.xyz;
                    if (!cut) {
                        var gv: vec3f;
                        if (params.n12.gradient == 1u) {
                            gv = gradient_tex(grad0, i, f);
                        } else {
                            if (nearest) { c = cell(vol0, i, lim0); }
                            gv = gradient(vol0, i, f, lim0, c) * dec0.x;
                        }
                        let gr = g0 * gv;
                        let gl = length(gr);
                        n = select(vec3f(0.0), -gr / gl, gl > 1e-12);
                    }
                    col = phong(col, n, view_dir, l0, h0, params.n12);
                    let a = col.a * w.x;
                    rgb += col.rgb * a;
                    alpha += a;
                }
            }
        }

        // Arteries, cut by plane 20, LUT (21), Phong (22), focus (23).
        if (t >= r2.x && t <= r2.y) {
            let v = o2 + t * d2;
            let d = dot(pos - plane_point, cp2.xyz) - cp2.w;
            if (in_box(v, hi2) && (!has_plane || d <= 0.0)) {
                let cut = has_plane && -d < step;
                let vb = floor(v);
                let f = v - vb;
                let i = vec3i(vb);
                let nearest = params.n3.interpolation == 1u;
                var c: array<f32, 8>;
                var value: f32;
                if (nearest) {
                    value = fetch(vol2, vec3i(floor(v + vec3f(0.5))), lim2);
                } else {
                    c = cell(vol2, i, lim2);
                    value = tri_cell(c, f);
                }
                value = value * dec2.x + dec2.y;
                let p = params.n21;
                let l = lut(p.lut, window01(value, p.window_center, p.window_width));
                var col = vec4f(l.rgb, l.a * p.opacity);
                if (col.a > 0.0) {
                    var n = cp2.xyz;
                    if (!cut) {
                        var gv: vec3f;
                        if (params.n22.gradient == 1u) {
                            gv = gradient_tex(grad2, i, f);
                        } else {
                            if (nearest) { c = cell(vol2, i, lim2); }
                            gv = gradient(vol2, i, f, lim2, c) * dec2.x;
                        }
                        let gr = g2 * gv;
                        let gl = length(gr);
                        n = select(vec3f(0.0), -gr / gl, gl > 1e-12);
                    }
                    col = phong(col, n, view_dir, l2, h2, params.n22);
                    fdist = length(pos - focus_pos);
                    col = focus(col, fdist, params.n23);
                    let a = col.a * w.y;
                    rgb += col.rgb * a;
                    alpha += a;
                }
            }
        }

        // Veins, cut by plane 30, LUT (31), Phong (32), focus (33).
        if (t >= r3.x && t <= r3.y) {
            let v = o3 + t * d3;
            let d = dot(pos - plane_point, cp3.xyz) - cp3.w;
            if (in_box(v, hi3) && (!has_plane || d <= 0.0)) {
                let cut = has_plane && -d < step;
                let vb = floor(v);
                let f = v - vb;
                let i = vec3i(vb);
                let nearest = params.n4.interpolation == 1u;
                var c: array<f32, 8>;
                var value: f32;
                if (nearest) {
                    value = fetch(vol3, vec3i(floor(v + vec3f(0.5))), lim3);
                } else {
                    c = cell(vol3, i, lim3);
                    value = tri_cell(c, f);
                }
                value = value * dec3.x + dec3.y;
                let p = params.n31;
                let l = lut(p.lut, window01(value, p.window_center, p.window_width));
                var col = vec4f(l.rgb, l.a * p.opacity);
                if (col.a > 0.0) {
                    var n = cp3.xyz;
                    if (!cut) {
                        var gv: vec3f;
                        if (params.n32.gradient == 1u) {
                            gv = gradient_tex(grad3, i, f);
                        } else {
                            if (nearest) { c = cell(vol3, i, lim3); }
                            gv = gradient(vol3, i, f, lim3, c) * dec3.x;
                        }
                        let gr = g3 * gv;
                        let gl = length(gr);
                        n = select(vec3f(0.0), -gr / gl, gl > 1e-12);
                    }
                    col = phong(col, n, view_dir, l3, h3, params.n32);
                    if (fdist < 0.0) { fdist = length(pos - focus_pos); }
                    col = focus(col, fdist, params.n33);
                    let a = col.a * w.z;
                    rgb += col.rgb * a;
                    alpha += a;
                }
            }
        }

        // Combine (linear) and composite (front to back).
        if (alpha > 0.0) {
            var a = clamp(min(alpha, 1.0), 0.0, 1.0);
            if (a < 1.0) {
                a = 1.0 - pow(1.0 - a, opacity_exp);
            }
            acc += (1.0 - acc.a) * vec4f(rgb / alpha * a, a);
        }
        if (!(acc.a < ert)) { break; }
        k += 1u;
        t = ta + (f32(k) + jit) * step;
        index += 1u;
    }
    return acc + (1.0 - acc.a) * vec4f(bg.rgb * bg.a, bg.a);
}

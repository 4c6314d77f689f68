// ---- volgraph prelude: fixed types and helpers every node body may use ----
// (`NV`, the number of volume slots, is declared just above by the compiler.)

const MAX_INTERVALS: u32 = 4u;
const T_FAR: f32 = 3.4e38;
const LUT_WIDTH: u32 = 256u;
const PI: f32 = 3.14159265358979;

// A ray in world millimetres; `dir` has unit length, so `t` is in mm.
struct Ray {
    origin: vec3f,
    dir: vec3f,
    focal: u32, // non-zero: a ray kind's `ray_focal` renders this ray (e.g. inside a lens)
}

// The pixel (framebuffer coordinates, centres at +0.5) the current
// invocation shades; set first thing by every fragment entry point, for
// per-ray bodies that read a pass texture at their pixel.
var<private> frag_pixel: vec2f;

// PCG's integer hash (Jarzynski & Olano 2020): the same bits on every GPU
// and in the CPU oracle (`encoding::pixel_jitter`).
fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// A pixel's sample offset in [0, 1): its ray samples at a + (k + offset)·step.
fn pixel_jitter(pixel: vec2f) -> f32 {
    let p = vec2u(pixel);
    return f32(pcg_hash(p.x + pcg_hash(p.y)) >> 8u) * (1.0 / 16777216.0);
}

// ½ (samples at step centres), or the pixel's jitter when the scene asks for it.
fn sample_offset(pixel: vec2f) -> f32 {
    if (frame.options.x > 0.5) {
        return pixel_jitter(pixel);
    }
    return 0.5;
}

// A volume a per-ray body (interval, ray, section) samples along the ray
// itself, through `field_value`. Built by the compiler from an extra input.
struct FieldRef {
    voxel_from_world: mat4x4f, // voxel index <- world mm (registration included)
    dims: vec3f,
    slot: u32,
    nearest: u32, // 1: nearest-neighbour (label maps), 0: trilinear
}

// Up to MAX_INTERVALS sorted, disjoint [a, b] ranges of the ray parameter t.
struct Intervals {
    count: u32,
    a: array<f32, 4>,
    b: array<f32, 4>,
}

// One volume's sample at a point of the ray.
struct Sample {
    value: f32,      // real data value (after slope/intercept), trilinear
    gradient: vec3f, // world-space gradient (value units per mm); zero unless the chain needs it
    normal: vec3f,   // unit shading normal: -gradient direction, or the cut-face normal
    pos: vec3f,      // world mm
    voxel: vec3f,    // continuous voxel index (voxel centres at integers)
    slot: u32,       // which volume slot of the graph
    on_cut: u32,     // 1 when the sample lies on the face cut by a clip node
}

// What a clip node says about a point: keep it? how far inside (mm)? the cut
// face's outward normal (used for shading when the sample lies on the cut face).
struct Clip {
    keep: bool,
    dist: f32,
    normal: vec3f,
}

// A plane from a control node (e.g. the master clip plane), world mm.
struct Plane {
    normal: vec3f,
    point: vec3f,
}

// A point from a control node (e.g. a shared focus of attention), world mm.
struct Point {
    pos: vec3f,
}

// What the composite stage sees besides the combined colour.
struct SampleCtx {
    t: f32,          // ray parameter of the sample (mm from the ray origin)
    step: f32,       // distance to the next sample (mm)
    pos: vec3f,      // world mm
    view_dir: vec3f, // unit vector from the sample towards the eye
    index: u32,      // sample number along the ray (samples where no chain is active are skipped)
    inside: u32,     // number of chains whose box contains the sample and whose clips keep it
    object: ObjectHit, // the segment (object) the sample belongs to; id 0 where no chain is segmented
}

// What a segmented classify kind (`classify_object`) says about its last
// sample, for two-level compositing: `id` is 1 + the object index (0: the
// sample belongs to no segment), `mode` how the composite treats the
// segment (0: front-to-back, 1: maximum intensity), and `value` the data
// value a MIP segment maximizes.
struct ObjectHit {
    id: u32,
    mode: u32,
    value: f32,
}

// Segmented multi-volume rendering (src/objects.rs): an object table in a
// node's uniform parameters, its TF and label rows in the atlas.
const MAX_OBJECTS: u32 = 16u;
const MAX_COMPONENTS: u32 = 32u;
const OBJECT_LABEL_ROWS: u32 = 256u; // 65536 labels, LUT_WIDTH per row

struct ObjectRecord {
    info: vec4u,     // x: mode (0 unshaded, 1 shaded, 2 mip, 3 iso), y: first component, z: components, w: visible
    clip_min: vec4f, // xyz: the object's clip box minimum (world mm); w: iso value (iso mode)
    clip_max: vec4f, // xyz: clip box maximum; w: opacity
    boundary: vec4f, // x: boundary iso, y: search steps, z: search step (mm), w: 1 for a blending object
}

struct ComponentRecord {
    tf: vec4u,     // x: volume index, y: atlas row (from the resource's first row), z: 1 for a 2D table
    window: vec4f, // x: window centre, y: window width, z: blend weight, w: gradient magnitude at the table's bottom
}

struct ObjectTable {
    count: vec4u, // x: objects (background included), y: components
    objects: array<ObjectRecord, MAX_OBJECTS>,
    components: array<ComponentRecord, MAX_COMPONENTS>,
}

// A screen-space polygon from a `polygon` parameter: `count` vertices (0 or
// 3..32) in normalized image coordinates ([0, 1]², y down); pts[i] holds
// vertex 2i in xy and vertex 2i + 1 in zw.
struct Polygon {
    count: u32,
    pts: array<vec4f, 16>,
}

struct VolumeInfo {
    voxel_from_world: mat4x4f, // inverse of the file affine (voxel index <- world mm)
    dims: vec4f,               // i, j, k extents; w: frames
    range: vec4f,              // x: min value, y: max value; z, w: texel decode (value = texel * z + w)
}

struct Frame {
    eye_from_clip: mat4x4f,    // inverse of projection x view rotation: clip -> world offset from the eye
    eye: vec4f,                // xyz: eye (world mm); w: 0 perspective, 1 orthographic
    forward: vec4f,            // camera viewing direction (unit)
    light: vec4f,              // xyz: direction towards a fixed light (unit)
    size: vec4f,               // width, height, 1/width, 1/height (pixels)
    background: vec4f,         // straight RGBA
    step: vec4f,               // x: sample distance (mm); y: opacity reference length (mm); z: max samples per ray
    options: vec4f,            // x: 1 = jitter the samples per pixel; y: 1 = skip empty space; z, w: 0
    volumes: array<VolumeInfo, NV>,
}

fn intervals_empty() -> Intervals {
    return Intervals(0u, array<f32, 4>(0.0, 0.0, 0.0, 0.0), array<f32, 4>(0.0, 0.0, 0.0, 0.0));
}

fn intervals_one(a: f32, b: f32) -> Intervals {
    var r = intervals_empty();
    if (b > a) {
        r.count = 1u;
        r.a[0] = a;
        r.b[0] = b;
    }
    return r;
}

// Appends [a, b] (which must start at or after the last interval) to `r`.
fn intervals_push(r: ptr<function, Intervals>, a: f32, b: f32) {
    if (b <= a || (*r).count >= MAX_INTERVALS) {
        return;
    }
    let n = (*r).count;
    (*r).a[n] = a;
    (*r).b[n] = b;
    (*r).count = n + 1u;
}

// Set intersection of two interval lists (both sorted and disjoint).
fn intervals_intersect(x: Intervals, y: Intervals) -> Intervals {
    var r = intervals_empty();
    for (var i = 0u; i < x.count; i++) {
        for (var j = 0u; j < y.count; j++) {
            intervals_push(&r, max(x.a[i], y.a[j]), min(x.b[i], y.b[j]));
        }
    }
    return r;
}

// Set union of two interval lists (both sorted and disjoint). When the result
// would need more than MAX_INTERVALS pieces, the closest neighbours merge,
// so the union only ever grows (a superset is safe for sampling extents).
fn intervals_union(x: Intervals, y: Intervals) -> Intervals {
    // Merge the endpoints in order of start.
    var a: array<f32, 8>;
    var b: array<f32, 8>;
    var n = 0u;
    var i = 0u;
    var j = 0u;
    loop {
        if (i >= x.count && j >= y.count) { break; }
        var sa: f32;
        var sb: f32;
        if (j >= y.count || (i < x.count && x.a[i] <= y.a[j])) {
            sa = x.a[i]; sb = x.b[i]; i++;
        } else {
            sa = y.a[j]; sb = y.b[j]; j++;
        }
        if (n > 0u && sa <= b[n - 1u]) {
            b[n - 1u] = max(b[n - 1u], sb);
        } else {
            a[n] = sa; b[n] = sb; n++;
        }
    }
    // Too many pieces: close the smallest gaps.
    while (n > MAX_INTERVALS) {
        var best = 1u;
        for (var k = 2u; k < n; k++) {
            if (a[k] - b[k - 1u] < a[best] - b[best - 1u]) { best = k; }
        }
        b[best - 1u] = b[best];
        for (var k = best; k + 1u < n; k++) { a[k] = a[k + 1u]; b[k] = b[k + 1u]; }
        n--;
    }
    var r = intervals_empty();
    for (var k = 0u; k < n; k++) { r.a[k] = a[k]; r.b[k] = b[k]; }
    r.count = n;
    return r;
}

// x minus [c0, c1]: cutting by exclusion leaves up to two pieces per interval.
fn intervals_subtract(x: Intervals, c0: f32, c1: f32) -> Intervals {
    if (c1 < c0) { return x; }
    var r = intervals_empty();
    for (var i = 0u; i < x.count; i++) {
        intervals_push(&r, x.a[i], min(x.b[i], c0));
        intervals_push(&r, max(x.a[i], c1), x.b[i]);
    }
    return r;
}

fn intervals_contains(x: Intervals, t: f32) -> bool {
    for (var i = 0u; i < x.count; i++) {
        if (t >= x.a[i] && t <= x.b[i]) { return true; }
    }
    return false;
}

// Entry and exit t of a ray through a sphere; t0 > t1 when it misses.
fn ray_sphere(origin: vec3f, dir: vec3f, center: vec3f, radius: f32) -> vec2f {
    let oc = origin - center;
    let b = dot(oc, dir);
    let disc = b * b - (dot(oc, oc) - radius * radius);
    if (disc < 0.0) { return vec2f(1.0, -1.0); }
    let h = sqrt(disc);
    return vec2f(-b - h, -b + h);
}

// The t-range where a ray lies in the half-space dot(n, x) <= d
// (-T_FAR / T_FAR for an unbounded end; x > y when it never does).
fn ray_halfspace(origin: vec3f, dir: vec3f, n: vec3f, d: f32) -> vec2f {
    let e = dot(n, origin) - d;
    let f = dot(n, dir);
    if (f > 0.0) { return vec2f(-T_FAR, -e / f); }
    if (f < 0.0) { return vec2f(-e / f, T_FAR); }
    return select(vec2f(1.0, -1.0), vec2f(-T_FAR, T_FAR), e <= 0.0);
}

// A cutting object met by the ray on [c.x, c.y] (c.x > c.y: missed):
// mode 0 (inclusion) keeps that segment, mode 1 (exclusion) removes it.
fn cut_object(ivs: Intervals, c: vec2f, mode: u32) -> Intervals {
    if (mode == 0u) {
        if (c.x > c.y) { return intervals_empty(); }
        return intervals_intersect(ivs, intervals_one(c.x, c.y));
    }
    return intervals_subtract(ivs, c.x, c.y);
}

// A sample's opacity for a sample distance `step` (mm), corrected against the
// scene's opacity reference length so the result does not depend on the step.
fn step_opacity(alpha: f32, step: f32) -> f32 {
    let a = clamp(alpha, 0.0, 1.0);
    if (a < 1.0) {
        return 1.0 - pow(1.0 - a, step / frame.step.y);
    }
    return a;
}

// Front-to-back "over": colour `c` with (corrected) opacity `a` behind `acc` (premultiplied).
fn composite_over(acc: vec4f, c: vec4f, a: f32) -> vec4f {
    return acc + (1.0 - acc.a) * vec4f(c.rgb * a, a);
}

// Vertex i of a polygon, in pixels of an image of `size` pixels.
fn polygon_vertex(pts: ptr<function, array<vec4f, 16>>, i: u32, size: vec2f) -> vec2f {
    let q = (*pts)[i / 2u];
    return select(q.xy, q.zw, (i & 1u) == 1u) * size;
}

// Even-odd rule: does the polygon contain `pixel` (framebuffer coordinates,
// centres at +0.5) of an image of `size` pixels? In pixels, and with the
// edge crossing compared without a division, so a pixel centre that lies
// off the edge by more than rounding is decided the same everywhere.
// A polygon of fewer than 3 vertices contains nothing.
fn polygon_contains(poly: Polygon, pixel: vec2f, size: vec2f) -> bool {
    let n = min(poly.count, 32u);
    if (n < 3u) { return false; }
    var pts = poly.pts;
    var inside = false;
    var j = n - 1u;
    for (var i = 0u; i < n; i++) {
        let a = polygon_vertex(&pts, i, size);
        let b = polygon_vertex(&pts, j, size);
        if ((a.y > pixel.y) != (b.y > pixel.y)) {
            // pixel.x < the edge's x at pixel.y, times (b.y - a.y).
            let lhs = (pixel.x - a.x) * (b.y - a.y);
            let rhs = (b.x - a.x) * (pixel.y - a.y);
            if ((b.y > a.y && lhs < rhs) || (b.y < a.y && lhs > rhs)) { inside = !inside; }
        }
        j = i;
    }
    return inside;
}

// Skull peeling's state machine (Beyer §5.2), shared by the skull-peeling
// composite and the view-independent skull mask pass. phase: 0 before the
// skin, 1 between skin and bone (accumulating, may be peeled), 2 inside bone,
// 3 behind bone (accumulating the brain), 4 no bone in front of the brain
// (T1): plain front-to-back from the skin on.
struct SkullPeel {
    acc: vec4f,       // premultiplied
    phase: u32,
    // Distances count samples (index differences times the step), so a
    // threshold that falls on the sample grid decides the same way everywhere.
    skin_index: u32,  // sample number of the first skin sample
    exit_index: u32,  // sample number where the ray last left bone
    exit_acc: vec4f,  // the accumulation at that point (T2 drops what follows)
}

// The CT values that decide skin and bone, and the T1 / T2 extensions (mm, 0: off).
struct SkullThresholds {
    bone: f32,
    skin: f32,
    t1: f32,
    t2: f32,
}

fn skull_peel_init() -> SkullPeel {
    return SkullPeel(vec4f(0.0), 0u, 0u, 0u, vec4f(0.0));
}

// One sample: straight colour `c`, the CT value `bone` there. Accumulates
// `c` unless the sample is bone (or the tissue between two pieces of one bone).
fn skull_peel_step(st: ptr<function, SkullPeel>, c: vec4f, ctx: SampleCtx, bone: f32, th: SkullThresholds) {
    let is_bone = bone > th.bone;
    if ((*st).phase == 0u) {
        if (bone <= th.skin && !is_bone) {
            // in front of the skin: nothing dense, but keep what is there
            (*st).acc = composite_over((*st).acc, c, step_opacity(c.a, ctx.step));
            return;
        }
        (*st).phase = 1u;
        (*st).skin_index = ctx.index;
    }
    if ((*st).phase == 1u) {
        if (th.t1 > 0.0 && f32(ctx.index - (*st).skin_index) * ctx.step > th.t1) {
            (*st).phase = 4u; // no bone near the skin: none in front of the brain
        } else if (is_bone) {
            (*st).acc = vec4f(0.0);
            (*st).phase = 2u;
            return;
        }
    }
    if ((*st).phase == 2u) {
        if (is_bone) { return; }
        (*st).phase = 3u;
        (*st).exit_index = ctx.index;
        (*st).exit_acc = (*st).acc;
    }
    if ((*st).phase == 3u && is_bone) {
        if (th.t2 > 0.0 && f32(ctx.index - (*st).exit_index) * ctx.step <= th.t2) {
            (*st).acc = (*st).exit_acc; // the same bone: drop the tissue in between
            (*st).phase = 2u;
            return;
        }
    }
    (*st).acc = composite_over((*st).acc, c, step_opacity(c.a, ctx.step));
}

// Whether nothing can reset the accumulation any more, so early termination
// may end the ray: not before the bone (opaque skin must not end the ray
// before the skull resets it), not within T2 of the bone's exit (a bone met
// there drops what was gathered since: the diploe between the skull's
// tables), but behind the bone once T2 has passed, or with no bone in front (T1).
fn skull_peel_settled(st: SkullPeel, ctx: SampleCtx, th: SkullThresholds) -> bool {
    return st.phase == 4u || (st.phase == 3u && (th.t2 <= 0.0 || f32(ctx.index - st.exit_index) * ctx.step > th.t2));
}

// The smallest gradient (value units per mm) that has a direction, for a
// volume whose values span `range` (x: min, y: max): below it, rounding.
fn normal_floor(range: vec4f) -> f32 {
    return 1e-5 * max(max(abs(range.x), abs(range.y)), 1e-12);
}

// Rotation about x, then y, then z, by angles in degrees (the transform node's convention).
fn rotation_xyz(deg: vec3f) -> mat3x3f {
    let r = radians(deg);
    let cx = cos(r.x); let sx = sin(r.x);
    let cy = cos(r.y); let sy = sin(r.y);
    let cz = cos(r.z); let sz = sin(r.z);
    let rx = mat3x3f(vec3f(1.0, 0.0, 0.0), vec3f(0.0, cx, sx), vec3f(0.0, -sx, cx));
    let ry = mat3x3f(vec3f(cy, 0.0, -sy), vec3f(0.0, 1.0, 0.0), vec3f(sy, 0.0, cy));
    let rz = mat3x3f(vec3f(cz, sz, 0.0), vec3f(-sz, cz, 0.0), vec3f(0.0, 0.0, 1.0));
    return rz * ry * rx;
}

// A volume's value at a world point, 0 outside its grid (see FieldRef).
fn field_value(f: FieldRef, world: vec3f) -> f32 {
    let v = (f.voxel_from_world * vec4f(world, 1.0)).xyz;
    if (any(v < vec3f(-0.5)) || any(v > f.dims - vec3f(0.5))) { return 0.0; }
    return field_fetch(f.slot, v, f.nearest == 1u);
}

// A FieldRef that samples nothing (an unconnected optional input): dims 0, so
// field_value is 0 everywhere.
fn field_none() -> FieldRef {
    return FieldRef(mat4x4f(), vec3f(0.0), 0xffffffffu, 0u);
}

// The same field, nearest-neighbour sampled (labels are exact integers).
fn field_nearest(f: FieldRef) -> FieldRef {
    var r = f;
    r.nearest = 1u;
    return r;
}

// World-space gradient (value units per mm) of a field at a world point: the
// central differences at the eight voxels around it, interpolated
// trilinearly (the chains' cell_gradient, from 48 exact voxel fetches, so a
// plateau of equal voxels has exactly no gradient), edges clamped; zero
// outside the grid.
fn field_gradient(f: FieldRef, world: vec3f) -> vec3f {
    let v = (f.voxel_from_world * vec4f(world, 1.0)).xyz;
    if (any(v < vec3f(-0.5)) || any(v > f.dims - vec3f(0.5))) { return vec3f(0.0); }
    let b = floor(v);
    let fr = v - b;
    var acc = vec3f(0.0);
    for (var n = 0u; n < 8u; n++) {
        let o = vec3f(f32(n & 1u), f32((n >> 1u) & 1u), f32((n >> 2u) & 1u));
        let p = b + o;
        // Voxel values: nearest fetches at voxel centres.
        let g = 0.5 * vec3f(
            field_fetch(f.slot, p + vec3f(1.0, 0.0, 0.0), true) - field_fetch(f.slot, p - vec3f(1.0, 0.0, 0.0), true),
            field_fetch(f.slot, p + vec3f(0.0, 1.0, 0.0), true) - field_fetch(f.slot, p - vec3f(0.0, 1.0, 0.0), true),
            field_fetch(f.slot, p + vec3f(0.0, 0.0, 1.0), true) - field_fetch(f.slot, p - vec3f(0.0, 0.0, 1.0), true),
        );
        let w = select(1.0 - fr, fr, o > vec3f(0.5));
        acc += w.x * w.y * w.z * g;
    }
    let m = f.voxel_from_world;
    return transpose(mat3x3f(m[0].xyz, m[1].xyz, m[2].xyz)) * acc;
}

// The unit shading normal of a gradient of volume slot `slot` (zero below
// the rounding floor, as for the chains' own gradients).
fn field_normal(slot: u32, g: vec3f) -> vec3f {
    let len = length(g);
    return select(vec3f(0.0), -g / len, len > normal_floor(frame.volumes[min(slot, NV - 1u)].range));
}

// The object index of a label through the label table starting at atlas row
// `base` (65536 labels; others, and negative values, are the background 0).
fn object_of_label(base: u32, label: f32) -> u32 {
    let l = round(label);
    if (l < 0.0 || l > 65535.0) { return 0u; }
    let i = u32(l);
    return u32(textureLoad(lut_atlas, vec2u(i & 255u, base + (i >> 8u)), 0).x);
}

// Unit vector from a world point towards the eye (headlight shading in
// bodies that have no view direction: orthographic cameras look along
// frame.forward).
fn view_dir_at(pos: vec3f) -> vec3f {
    if (frame.eye.w > 0.5) { return -frame.forward.xyz; }
    return normalize(frame.eye.xyz - pos);
}

// Two-sided Blinn-Phong with a headlight (the phong node's arithmetic);
// a zero normal leaves the colour unshaded.
fn headlight_phong(c: vec4f, normal: vec3f, view: vec3f, k: vec4f) -> vec4f {
    if (dot(normal, normal) < 0.25) { return c; }
    let n = select(-normal, normal, dot(normal, view) >= 0.0);
    let diff = max(dot(n, view), 0.0);
    let spec = pow(max(dot(n, view), 0.0), k.w);
    let rgb = c.rgb * (k.x + k.y * diff) + vec3f(k.z * spec);
    return vec4f(min(rgb, vec3f(1.0)), c.a);
}

// Entry and exit t of a ray through the box [lo, hi]; t0 > t1 when it misses.
fn ray_box(origin: vec3f, dir: vec3f, lo: vec3f, hi: vec3f) -> vec2f {
    let inv = 1.0 / dir;
    let ta = (lo - origin) * inv;
    let tb = (hi - origin) * inv;
    let tmin = min(ta, tb);
    let tmax = max(ta, tb);
    return vec2f(max(max(tmin.x, tmin.y), tmin.z), min(min(tmax.x, tmax.y), tmax.z));
}

fn voxel_fetch(tex: texture_3d<f32>, i: vec3i) -> f32 {
    let hi = vec3i(textureDimensions(tex)) - vec3i(1);
    return textureLoad(tex, clamp(i, vec3i(0), hi), 0).x;
}

// Trilinear interpolation in voxel-index space (voxel centres at integers),
// clamped at the edges. Done by hand so it is exact on every backend and
// matches the CPU reference bit for bit in f32.
fn voxel_trilinear(tex: texture_3d<f32>, v: vec3f) -> f32 {
    let b = floor(v);
    let f = v - b;
    let i = vec3i(b);
    let c000 = voxel_fetch(tex, i);
    let c100 = voxel_fetch(tex, i + vec3i(1, 0, 0));
    let c010 = voxel_fetch(tex, i + vec3i(0, 1, 0));
    let c110 = voxel_fetch(tex, i + vec3i(1, 1, 0));
    let c001 = voxel_fetch(tex, i + vec3i(0, 0, 1));
    let c101 = voxel_fetch(tex, i + vec3i(1, 0, 1));
    let c011 = voxel_fetch(tex, i + vec3i(0, 1, 1));
    let c111 = voxel_fetch(tex, i + vec3i(1, 1, 1));
    let x00 = mix(c000, c100, f.x);
    let x10 = mix(c010, c110, f.x);
    let x01 = mix(c001, c101, f.x);
    let x11 = mix(c011, c111, f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

fn voxel_nearest(tex: texture_3d<f32>, v: vec3f) -> f32 {
    return voxel_fetch(tex, vec3i(floor(v + vec3f(0.5))));
}

// The 2×2×2 voxels around v, fetched once, for value and gradient.
struct Cell {
    base: vec3i,
    f: vec3f,
    c: array<f32, 8>, // corner x + 2y + 4z
}

fn voxel_cell(tex: texture_3d<f32>, v: vec3f) -> Cell {
    let b = floor(v);
    let i = vec3i(b);
    var cell: Cell;
    cell.base = i;
    cell.f = v - b;
    for (var n = 0u; n < 8u; n++) {
        cell.c[n] = voxel_fetch(tex, i + vec3i(i32(n & 1u), i32((n >> 1u) & 1u), i32((n >> 2u) & 1u)));
    }
    return cell;
}

// Trilinear value of a cell: the same operations, in the same order, as voxel_trilinear.
fn cell_value(cell: Cell) -> f32 {
    let f = cell.f;
    let x00 = mix(cell.c[0], cell.c[1], f.x);
    let x10 = mix(cell.c[2], cell.c[3], f.x);
    let x01 = mix(cell.c[4], cell.c[5], f.x);
    let x11 = mix(cell.c[6], cell.c[7], f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

// The central-difference gradient of the trilinear field at the cell's point
// (equal to voxel_gradient, edges clamped alike): central differences at the
// eight corners, interpolated, from the cell plus its 24 outer neighbours.
fn cell_gradient(tex: texture_3d<f32>, cell: Cell) -> vec3f {
    var acc = vec3f(0.0);
    for (var n = 0u; n < 8u; n++) {
        let o = vec3i(i32(n & 1u), i32((n >> 1u) & 1u), i32((n >> 2u) & 1u));
        let p = cell.base + o;
        // Along each axis one neighbour is the cell's other corner, the other
        // lies outside the cell on the side s = 2o - 1.
        let s = 2 * o - vec3i(1);
        let outside = vec3f(
            voxel_fetch(tex, p + vec3i(s.x, 0, 0)),
            voxel_fetch(tex, p + vec3i(0, s.y, 0)),
            voxel_fetch(tex, p + vec3i(0, 0, s.z)),
        );
        let inside = vec3f(cell.c[n ^ 1u], cell.c[n ^ 2u], cell.c[n ^ 4u]);
        let g = 0.5 * vec3f(s) * (outside - inside);
        let w = mix(1.0 - cell.f, cell.f, vec3f(o));
        acc += w.x * w.y * w.z * g;
    }
    return acc;
}

// Central-difference gradient in voxel-index space.
fn voxel_gradient(tex: texture_3d<f32>, v: vec3f) -> vec3f {
    let dx = voxel_trilinear(tex, v + vec3f(1.0, 0.0, 0.0)) - voxel_trilinear(tex, v - vec3f(1.0, 0.0, 0.0));
    let dy = voxel_trilinear(tex, v + vec3f(0.0, 1.0, 0.0)) - voxel_trilinear(tex, v - vec3f(0.0, 1.0, 0.0));
    let dz = voxel_trilinear(tex, v + vec3f(0.0, 0.0, 1.0)) - voxel_trilinear(tex, v - vec3f(0.0, 0.0, 1.0));
    return 0.5 * vec3f(dx, dy, dz);
}

// Trilinear interpolation of a precomputed gradient texture (xyz: central
// differences at the voxel centres, voxel-index units).
fn voxel_gradient_tex(tex: texture_3d<f32>, v: vec3f) -> vec3f {
    let b = floor(v);
    let f = v - b;
    let i = vec3i(b);
    let hi = vec3i(textureDimensions(tex)) - vec3i(1);
    let at = i32(0);
    var acc = vec3f(0.0);
    for (var corner = 0u; corner < 8u; corner++) {
        let o = vec3i(i32(corner & 1u), i32((corner >> 1u) & 1u), i32((corner >> 2u) & 1u));
        let w = mix(1.0 - f, f, vec3f(o));
        acc += w.x * w.y * w.z * textureLoad(tex, clamp(i + o, vec3i(at), hi), 0).xyz;
    }
    return acc;
}

// Row `row` of the transfer-function atlas at x in [0, 1], linearly
// interpolated between its LUT_WIDTH texels (texel i sits at i / (LUT_WIDTH - 1)).
fn lut_lookup(row: u32, x: f32) -> vec4f {
    let u = clamp(x, 0.0, 1.0) * f32(LUT_WIDTH - 1u);
    let i0 = min(u32(floor(u)), LUT_WIDTH - 1u);
    let i1 = min(i0 + 1u, LUT_WIDTH - 1u);
    let f = u - f32(i0);
    return mix(textureLoad(lut_atlas, vec2u(i0, row), 0), textureLoad(lut_atlas, vec2u(i1, row), 0), f);
}

const LUT2D_ROWS: u32 = 64u;

// A 2D table starting at atlas row `base`: x across (value), y down
// (gradient magnitude), both in [0, 1], bilinear.
fn lut2d_lookup(base: u32, x: f32, y: f32) -> vec4f {
    let v = clamp(y, 0.0, 1.0) * f32(LUT2D_ROWS - 1u);
    let r0 = min(u32(floor(v)), LUT2D_ROWS - 1u);
    let r1 = min(r0 + 1u, LUT2D_ROWS - 1u);
    return mix(lut_lookup(base + r0, x), lut_lookup(base + r1, x), v - f32(r0));
}

// Maps a value through a window (centre, width) to [0, 1].
fn window01(value: f32, center: f32, width: f32) -> f32 {
    return clamp((value - center) / max(width, 1e-20) + 0.5, 0.0, 1.0);
}

fn luminance(c: vec3f) -> f32 {
    return dot(c, vec3f(0.2126, 0.7152, 0.0722));
}

// General 4x4 inverse (cofactor expansion); used once per ray, not per sample.
fn inverse4(m: mat4x4f) -> mat4x4f {
    let a00 = m[0][0]; let a01 = m[0][1]; let a02 = m[0][2]; let a03 = m[0][3];
    let a10 = m[1][0]; let a11 = m[1][1]; let a12 = m[1][2]; let a13 = m[1][3];
    let a20 = m[2][0]; let a21 = m[2][1]; let a22 = m[2][2]; let a23 = m[2][3];
    let a30 = m[3][0]; let a31 = m[3][1]; let a32 = m[3][2]; let a33 = m[3][3];
    let b00 = a00 * a11 - a01 * a10;
    let b01 = a00 * a12 - a02 * a10;
    let b02 = a00 * a13 - a03 * a10;
    let b03 = a01 * a12 - a02 * a11;
    let b04 = a01 * a13 - a03 * a11;
    let b05 = a02 * a13 - a03 * a12;
    let b06 = a20 * a31 - a21 * a30;
    let b07 = a20 * a32 - a22 * a30;
    let b08 = a20 * a33 - a23 * a30;
    let b09 = a21 * a32 - a22 * a31;
    let b10 = a21 * a33 - a23 * a31;
    let b11 = a22 * a33 - a23 * a32;
    let det = b00 * b11 - b01 * b10 + b02 * b09 + b03 * b08 - b04 * b07 + b05 * b06;
    let s = 1.0 / det;
    return mat4x4f(
        vec4f(a11 * b11 - a12 * b10 + a13 * b09, a02 * b10 - a01 * b11 - a03 * b09, a31 * b05 - a32 * b04 + a33 * b03, a22 * b04 - a21 * b05 - a23 * b03) * s,
        vec4f(a12 * b08 - a10 * b11 - a13 * b07, a00 * b11 - a02 * b08 + a03 * b07, a32 * b02 - a30 * b05 - a33 * b01, a20 * b05 - a22 * b02 + a23 * b01) * s,
        vec4f(a10 * b10 - a11 * b08 + a13 * b06, a01 * b08 - a00 * b10 - a03 * b06, a30 * b04 - a31 * b02 + a33 * b00, a21 * b02 - a20 * b04 - a23 * b00) * s,
        vec4f(a11 * b07 - a10 * b09 - a12 * b06, a00 * b09 - a01 * b07 + a02 * b06, a31 * b01 - a30 * b03 - a32 * b00, a20 * b03 - a21 * b01 + a22 * b00) * s,
    );
}

// The default ray when the graph has no ray node: through the pixel centre,
// from the near plane, for both perspective and orthographic cameras.
// Unprojected as an offset from the eye, never through the far plane: the far
// point's w cancels to 1e-4 in f32, and the ray it gives is off by up to 0.05 mm
// at 0.5 m, differently on every GPU (render::data::camera_ray, its twin, says more).
fn camera_ray(pixel: vec2f) -> Ray {
    let ndc = vec2f(pixel.x * frame.size.z * 2.0 - 1.0, 1.0 - pixel.y * frame.size.w * 2.0);
    let near = frame.eye_from_clip * vec4f(ndc, 0.0, 1.0);
    let p0 = near.xyz / near.w;
    var dir = normalize(p0);
    if (frame.eye.w > 0.5) {
        dir = frame.forward.xyz;
    }
    return Ray(frame.eye.xyz + p0, dir, 0u);
}

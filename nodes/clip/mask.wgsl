fn clip(pos: vec3f, p: Params, mask: Sample) -> Clip {
    let inside = mask.value > p.threshold;
    // A mask has no cut face: the exposed surface keeps its own gradient normal.
    return Clip(select(!inside, inside, p.keep == 1u), T_FAR, vec3f(0.0));
}

fn interval(ray: Ray, ivs: Intervals, p: Params, a: Intervals, b: Intervals) -> Intervals {
    return intervals_intersect(ivs, intervals_union(a, b));
}

def reward_function(params):
    """Stay on the track and near the centre line; a little extra for speed."""
    if not params["all_wheels_on_track"]:
        return 1e-3
    half_width = 0.5 * params["track_width"]
    centre = 1.0 - (params["distance_from_center"] / half_width) ** 2
    return float(max(centre, 1e-3) + 0.2 * params["speed"])

import math


def reward_function(params):
    """On track, and on the other side of the centre line from the next box."""
    if not params["all_wheels_on_track"] or params["is_crashed"]:
        return 1e-3
    reward = 1.0
    objects = params["objects_location"]
    if objects:
        nxt = params["closest_objects"][1]
        ox, oy = objects[nxt]
        dist = math.hypot(ox - params["x"], oy - params["y"])
        same_side = params["objects_left_of_center"][nxt] == params["is_left_of_center"]
        if same_side and dist < 1.0:
            reward *= 0.2
    return float(reward)

"""Avoiding boxes and bots by lanes, the idea of the AWS console's object-avoidance example.

The paper's object-avoidance and head-to-bot rewards (Table 2) pay for the centre line and
take off 2·exp(-d/0.5) (3·exp(-d/0.4) for bots) near the nearest object; close to it that
penalty pulls every step down to the 1e-3 floor, on whichever side of it the car is, so only
the crash itself says which way to go. This one says it every step: the road earns 1, and
4 more unless the car is in the next object's lane (a box or a bot: `objects_location` holds
both) and within 0.8 m of it, when it earns less the closer it is. A third term, the lap's
average progress per step so far, pays for getting round rather than weaving. Off the track
or after a crash a step earns 1e-3, as the console's examples do. (It stands alone, as the
console runs one file, so it repeats the lane test of examples/drfc/object_avoidance.)
"""

import math


def reward_function(params):
    if params["is_offtrack"] or params["is_crashed"] or not params["all_wheels_on_track"]:
        return 1e-3

    avoid = 1.0
    objects = params["objects_location"]
    if objects:
        ahead = params["closest_objects"][1]
        ox, oy = objects[ahead]
        distance = math.hypot(ox - params["x"], oy - params["y"])
        same_lane = params["objects_left_of_center"][ahead] == params["is_left_of_center"]
        if same_lane:
            if distance < 0.3:
                avoid = 1e-3
            elif distance < 0.5:
                avoid = 0.2
            elif distance < 0.8:
                avoid = 0.5

    steps = max(params["steps"], 1)
    progress_rate = params["progress"] / steps
    return float(1.0 + 4.0 * avoid + 4.0 * progress_rate)

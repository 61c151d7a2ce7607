"""A waypoint-heading reward, the console's "direction" example: point the car along the
track, between the two closest waypoints, and stay on it.

The reward starts at 1.0 and is cut to a tenth when the car's heading is more than 10
degrees off the direction of the track at the car; off track it is 1e-3.
"""
import math


def reward_function(params):
    waypoints = params["waypoints"]
    closest_waypoints = params["closest_waypoints"]
    heading = params["heading"]

    if not params["all_wheels_on_track"]:
        return 1e-3

    reward = 1.0
    prev_point = waypoints[closest_waypoints[0]]
    next_point = waypoints[closest_waypoints[1]]

    # Direction of the centre line at the car, in degrees (-180, 180].
    track_direction = math.degrees(
        math.atan2(next_point[1] - prev_point[1], next_point[0] - prev_point[0])
    )
    direction_diff = abs(track_direction - heading)
    if direction_diff > 180:
        direction_diff = 360 - direction_diff

    if direction_diff > 10.0:
        reward *= 0.1

    return float(reward)

"""The AWS DeepRacer console's first example reward: stay near the centre line.

Three bands around the centre line, a tenth, a quarter and half of the track width, earn
1.0, 0.5 and 0.1; anything further out earns 1e-3 (the car is probably off track).
"""


def reward_function(params):
    track_width = params["track_width"]
    distance_from_center = params["distance_from_center"]

    marker_1 = 0.1 * track_width
    marker_2 = 0.25 * track_width
    marker_3 = 0.5 * track_width

    if distance_from_center <= marker_1:
        reward = 1.0
    elif distance_from_center <= marker_2:
        reward = 0.5
    elif distance_from_center <= marker_3:
        reward = 0.1
    else:
        reward = 1e-3  # likely crashed or close to off track

    return float(reward)

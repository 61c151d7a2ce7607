"""Speed-aware reward, the community's "progress per step" idea.

Every step earns the lap's average progress per step so far (per cent of the lap per step,
about 0.2 at the paper's 0.6 m/s on reInvent2019_wide and 1.5 at 4 m/s): a faster car earns
more per step, and discounting (gamma 0.99) makes reward that comes sooner worth more. A
finished lap adds a bonus that grows as the lap gets shorter, so the agent is paid for the
lap time itself, not just for progress. Off the track a step earns 1e-3, as the console's
examples do.
"""


def reward_function(params):
    if params["is_offtrack"] or not params["all_wheels_on_track"]:
        return 1e-3
    steps = max(params["steps"], 1)
    progress = params["progress"]
    reward = progress / steps
    if progress >= 100.0:
        # 15 steps per second: 150 steps is a 10 s lap, worth a bonus of 100.
        reward += 100.0 * 150.0 / steps
    return float(reward)

"""Where the simulator package meets its training half (the `racer-deepracer-train` wheel).

racer.Trainer, racer.Policy and the `racer` command live in a second wheel because they link
libtorch; a gym user installs only this one and never needs torch.
"""

from __future__ import annotations


def native():
    """The training native module, or an ImportError that says what to install."""
    try:
        import racer_train
    except ImportError as e:
        if getattr(e, "name", None) != "racer_train":
            raise
        raise ImportError(
            "racer's training part (racer.Trainer, racer.Policy, the racer command) is not installed in this "
            'Python environment. Install it with:\n    pip install "racer-deepracer[train]"'
        ) from None
    return racer_train.load()

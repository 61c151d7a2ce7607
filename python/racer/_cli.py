"""The `racer` command of the pip package: the racer program, run inside this Python.

So a reward file (`reward_function = "my_reward.py"`) imports what this environment has
installed, and libtorch is this environment's torch. The program itself is the Rust one
(`racer --help`); it needs the training part (`pip install "racer-deepracer[train]"`).
"""

from __future__ import annotations

import signal
import sys


def main() -> int:
    try:
        from racer._train import native

        train = native()
    except ImportError as e:
        print(f"racer: error: {e}", file=sys.stderr)
        return 2
    # The program's own behaviour on Ctrl-C (stop at once; a resumed run continues from the
    # last checkpoint) rather than Python's KeyboardInterrupt, which Rust code never sees.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    sys.stdout.flush()
    return train.cli(["racer", *sys.argv[1:]])


if __name__ == "__main__":
    sys.exit(main())

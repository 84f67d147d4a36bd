"""``python -m crl_sb3.zoo train|enjoy ...`` (see [`crl_sb3.zoo.entry`][])."""

import sys

try:
    from crl_sb3.zoo.entry import main
except KeyboardInterrupt:  # Ctrl-C while the zoo's modules load: one line, not a traceback
    print("python -m crl_sb3.zoo: interrupted while starting: nothing was written", file=sys.stderr)
    raise SystemExit(130) from None

if __name__ == "__main__":
    raise SystemExit(main())

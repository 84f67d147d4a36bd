"""``python -m crl_sb3.zoo train|enjoy ...`` (see [`crl_sb3.zoo.entry`][])."""

from crl_sb3.zoo.entry import main

if __name__ == "__main__":
    raise SystemExit(main())

"""Swept values from the command line and their Cartesian product.

One syntax for every swept option: a value `v`, a list `a,b,c`, or a range `LO:HI:N`
(N evenly spaced values, ends included). Several swept options form their Cartesian product.
"""

from __future__ import annotations

import itertools
import math
from typing import Callable, Sequence


def parse_values(name: str, text: str, cast: Callable = float) -> list:
  """Parses `v`, `a,b,c` or `LO:HI:N` for option `name`; a clear ValueError names the option."""
  text = str(text).strip()
  if not text:
    raise ValueError(f"--{name}: empty value")
  try:
    if ":" in text:
      parts = text.split(":")
      if len(parts) != 3:
        raise ValueError("a range is LO:HI:N")
      lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
      if n < 1:
        raise ValueError(f"N must be at least 1, got {n}")
      if hi < lo:
        raise ValueError(f"range reversed: LO {lo:g} > HI {hi:g}")
      if n == 1 and hi != lo:
        raise ValueError("N = 1 needs LO = HI")
      values = [lo + (hi - lo) * i / max(n - 1, 1) for i in range(n)]
      values = [cast(round(v, 12)) for v in values]
    else:
      values = [cast(v.strip()) for v in text.split(",")]
  except ValueError as e:
    raise ValueError(f"--{name}: cannot read {text!r} ({e}); expected a value, a list a,b,c or a range LO:HI:N") from None
  for v in values:
    if isinstance(v, float) and not math.isfinite(v):
      raise ValueError(f"--{name}: {v} is not finite")
  return values


def product(swept: dict[str, Sequence]) -> list[dict]:
  """All combinations of the swept values, in a stable order (last option varies fastest)."""
  names = list(swept)
  return [dict(zip(names, combo)) for combo in itertools.product(*(swept[n] for n in names))]


def on_off(text: str) -> bool:
  t = str(text).strip().lower()
  if t in ("on", "1", "true", "yes"):
    return True
  if t in ("off", "0", "false", "no", "limp"):
    return False
  raise ValueError(f"expected on or off, got {text!r}")

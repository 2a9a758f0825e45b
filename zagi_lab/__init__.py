"""The lab bench: experiments that need both sides of the stack in one process.

Nothing that flies imports this package; it imports what flies.

- :mod:`zagi_lab.bench`         -- :class:`Bench`: the SITL world and the autopilot's flight core
  back to back, without sockets (step responses, controller comparisons, tests of the flight code)
- :mod:`zagi_lab.book_model`    -- the book's printed linear model (Eqs. 2.39/2.41) and noise (Eq. 4.36)
- :mod:`zagi_lab.bookcases`     -- the estimation experiments of Chs. 4-6 as data, and their runner
- :mod:`zagi_lab.airdata_cases` -- the Ch. 7 air-data cases on the SITL's sensors
- :mod:`zagi_lab.lossy_proxy`   -- a loopback UDP proxy that drops a share of the datagrams (seeded)
"""

from .bench import Bench

__all__ = ["Bench"]

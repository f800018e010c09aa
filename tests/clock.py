"""A virtual wall clock for the asyncio tests of the app and the teleop: no sleeps, no timing assumptions."""

import asyncio
import selectors


class VirtualClockLoop(asyncio.SelectorEventLoop):
    """An asyncio loop on a virtual wall clock (:meth:`time`, :attr:`now`, s): waiting for a timer takes no real
    time, so a motion paced to real time runs as fast as the machine goes and what happens when is deterministic.
    Code that should take wall time (a slow render) advances :attr:`now` itself."""

    def __init__(self):
        self.now = 0.0
        loop = self

        class Selector(selectors.DefaultSelector):
            def select(self, timeout=None):
                if timeout is None:
                    raise RuntimeError("the scenario waits for nothing scheduled: it would never end")
                loop.now += max(timeout, 0.0)  # idle until the next timer: jump to it
                return super().select(0)

        super().__init__(Selector())

    def time(self) -> float:
        return self.now

    def run_scenario(self, scenario, *closables, timeout: float = 120.0):
        """Run the coroutine ``scenario`` to its end (at most ``timeout`` virtual s), then close this loop and
        ``closables``; what the scenario returned."""
        try:
            return self.run_until_complete(asyncio.wait_for(scenario, timeout=timeout))
        finally:
            self.close()
            for thing in closables:
                thing.close()

"""The actor Ray tasks report progress to (its own module, importing nothing: the actor's process starts fast)."""


class Reporter:
    """Collects (env, stored, failures) reports; the driver drains them (an actor runs its calls one at a time)."""

    def __init__(self):
        self.events: list = []

    def report(self, env: int, stored: int, failures: int) -> None:
        self.events.append((env, stored, failures))

    def sync(self) -> None:
        """Nothing: a task waits on it so that its reports (one caller's calls run in order) are taken first."""

    def drain(self) -> list:
        out, self.events = self.events, []
        return out

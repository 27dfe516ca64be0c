"""Driver errors: each says which instrument or channel, what happened, and what to do."""


class DriverError(RuntimeError):
    """An instrument problem that ends the run in the safe state.

    `where_left` is where the tip was left once its microscope was closed, in words, where the station says more
    than its message does (a Nanonis controller: the origin, the Z controller's state); None otherwise.
    """

    where_left: str | None = None


class LimitError(DriverError):
    """A requested offset outside a channel's limits; refused before anything was written."""


class InstrumentError(DriverError):
    """An instrument did not answer, answered nonsense, or reported an error."""


class StationError(ValueError):
    """A station file that cannot be used. `problems` holds one `FILE: FIELD: reason` line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))

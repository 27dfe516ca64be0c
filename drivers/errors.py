"""Driver errors: each says which instrument or channel, what happened, and what to do."""


class DriverError(RuntimeError):
    """An instrument problem that ends the run in the safe state."""


class LimitError(DriverError):
    """A requested offset outside a channel's limits; refused before anything was written."""


class InstrumentError(DriverError):
    """An instrument did not answer, answered nonsense, or reported an error."""


class StationError(ValueError):
    """A station file that cannot be used. `problems` holds one `FILE: FIELD: reason` line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))

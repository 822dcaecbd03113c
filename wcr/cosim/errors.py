"""The one error of the co-simulation layer: a system that cannot be opened, checked or run, said
in one line in the user's terms (the component, connection, variable, unit or archive member)."""


class CosimError(RuntimeError):
    """``component`` and ``time`` where a component refused; ``result``: the rows recorded
    before the refusal (a structured array), or None."""

    def __init__(self, message, component=None, time=None, result=None):
        super().__init__(" ".join(str(message).split()))      # one line, whatever it quotes
        self.component, self.time, self.result = component, time, result

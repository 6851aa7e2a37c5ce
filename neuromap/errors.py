"""The two exception types the command line turns into exit codes.

- :class:`UserError`: bad input from the user (file, flag, model, profile): one ``error: ...``
  line on stderr, exit code **2**.
- :class:`ToolError`: the tool itself failed (a backend crashed or is missing, a Lava run passed
  its ``--deadline``): one ``error: ...`` line per failure on stderr, exit code **3**.

Nothing else should be caught that broadly; any other exception is a bug and keeps its traceback.
"""


class UserError(Exception):
    """Bad input from the user (file, flag, model, profile). Message is one line, no traceback."""

    exit_code = 2

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))  # always a single line


class ToolError(Exception):
    """The tool failed (not the input): exit code 3, one ``error:`` line per entry of ``lines``.

    ``lines`` (default: the message) lets one failure report several independent causes, e.g. one
    line per failed backend of ``neuromap validate``."""

    exit_code = 3

    def __init__(self, message: str, lines: list[str] | None = None):
        msg = " ".join(str(message).split())
        super().__init__(msg)
        self.lines = [" ".join(str(x).split()) for x in lines] if lines else [msg]

"""The error type for bad user input (parameters, logs, configs)."""


class InputError(ValueError):
  """Bad input from a user: the message is one line naming the field and value.

  The command line prints `error: <message>` and exits with status 2 instead of
  a traceback.
  """


class OutputExists(InputError):
  """An output the call would replace exists, and replacing it was not asked for. `action` says what replacing
  would do ("overwrite it", "discard it"); the command line offers its --force for it."""

  def __init__(self, message: str, action: str = "overwrite it"):
    super().__init__(message)
    self.action = action

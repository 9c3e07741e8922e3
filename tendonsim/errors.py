"""The error type for bad user input (parameters, logs, configs)."""

MAX_MESSAGE = 290  # characters: with the command line's "error: " prefix, a line of at most 300


class InputError(ValueError):
  """Bad input from a user: the message is one line naming the field and value.

  The command line prints `error: <message>` and exits with status 2 instead of
  a traceback. The message is folded onto one line and cut to MAX_MESSAGE
  characters, so that no value (a 10^7-element array, a binary file's bytes)
  can flood the terminal.
  """

  def __init__(self, message: str = ""):
    text = " ".join(str(message).split())
    if len(text) > MAX_MESSAGE:
      text = text[:MAX_MESSAGE - 4] + " ..."
    super().__init__(text)


class OutputExists(InputError):
  """An output the call would replace exists, and replacing it was not asked for. `action` says what replacing
  would do ("overwrite it", "discard it"); the command line offers its --force for it."""

  def __init__(self, message: str, action: str = "overwrite it"):
    super().__init__(message)
    self.action = action

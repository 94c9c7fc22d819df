"""Standard output that may be closed or full: a closed pipe (``| head -n 0``) ends the
output quietly and the command keeps its status; a failing write (``>/dev/full``) is one
line on stderr and status 2 (main)."""

import os
import sys


class StdoutError(Exception):
    """Standard output could not be written (not a closed pipe); the message is one line."""


def silence():
    """Point the stdout file descriptor at /dev/null, so that the interpreter's last flush
    of a closed or failing stdout says nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def say(lines):
    """Print the lines and flush them: a closed pipe is silenced, another failure raises
    StdoutError."""
    try:
        for line in lines:
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:
        silence()
    except OSError as error:
        silence()
        raise StdoutError(f"cannot write to standard output: {error.strerror or error}") from None

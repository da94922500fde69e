"""Spoken feedback: espeak-ng when it is installed, printed text always."""

import shutil
import subprocess

__all__ = ["Speaker"]


class Speaker:
    """Says a line (without waiting for it to be spoken) and prints it."""

    def __init__(self, *, voice: bool = True, printer=print) -> None:
        self._espeak = shutil.which("espeak-ng") if voice else None
        self._print = printer

    @property
    def speaks(self) -> bool:
        return self._espeak is not None

    def say(self, text: str) -> None:
        self._print(f'  robot says: "{text}"')
        if self._espeak:
            subprocess.Popen(
                [self._espeak, text], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
            )

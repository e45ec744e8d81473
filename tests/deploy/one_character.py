"""A characters folder holding only ict-generic (a link to the bundled one):
servers in tests/deploy train or load one model, not two, so they start in
half the time (a sanitizer build trains slowly)."""
import os
import tempfile


def one_character(characters, name="ict-generic"):
    d = tempfile.mkdtemp(prefix="sketchface-chars-")
    os.symlink(os.path.join(os.path.abspath(characters), name), os.path.join(d, name))
    return d


def shared_models(build):
    """A model cache the tests/deploy suites share within a build folder: the
    first server trains (slow in a sanitizer build), the others load it."""
    d = os.path.join(build, "tests", "deploy-models")
    os.makedirs(d, exist_ok=True)
    return d

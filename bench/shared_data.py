"""Where the shared scene data is: $COVTRACE_SHARED, else a `shared` folder beside the repository (or
beside its worktree folder), else /work/shared; exits with a message when none has scenes/."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def shared_dir():
    if "COVTRACE_SHARED" in os.environ:
        return os.environ["COVTRACE_SHARED"]
    for c in (os.path.join(ROOT, "..", "shared"), os.path.join(ROOT, "..", "..", "shared"), "/work/shared"):
        if os.path.isdir(os.path.join(c, "scenes")):
            return os.path.abspath(c)
    sys.exit("shared scenes not found; set COVTRACE_SHARED")

"""The ``safewalk`` command.

Subcommands::

    safewalk run SCENARIO [--method M] [--out DIR] [--seed N] [--set KEY=VALUE ...] [--video]
                 [--quiet]
    safewalk scenario list
    safewalk scenario show SCENARIO [--set KEY=VALUE ...]
    safewalk estimate SCENARIO [--out DIR] [--seed N] [--set KEY=VALUE ...]
    safewalk bench [SCENARIO] [--seconds S] [--repeats N] [--method M] [--profile]
                   [--set KEY=VALUE ...]
    safewalk margin [SCENARIO] [--n N] [--validate N] [--workers W] [--seed S] [--out DIR]
                    [--set KEY=VALUE ...]
    safewalk capability [SCENARIO] [--forces N [N ...]] [--n N] [--workers W] [--seed S]
                        [--out DIR] [--set KEY=VALUE ...]
    safewalk sweep SCENARIO --n N --method M [M ...] --out DIR [--workers W]
                   [--backend local|ray] [--ray-address ADDRESS] [--seed S] [--resume]
                   [--set KEY=VALUE ...]
    safewalk view SCENARIO [--method M] [--seed N] [--set KEY=VALUE ...]
    safewalk compare [SCENARIO] [--out DIR] [--seed N] [--workers W] [--video-fps F]
                     [--video-size WxH] [--set KEY=VALUE ...] [--quiet]

Exit codes: 0 the command completed (for ``run``: the episode ran to an end, whatever its status —
reached, fell, timeout, blocked and diverged are results, not errors); 1 the simulation could
not start (model not found, simulator unavailable); 2 a usage or input error (bad argument,
invalid scenario), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM). Every error is one line
``safewalk: error: ...`` on stderr, never a traceback; bugs inside the simulation stack are not
caught here, so they keep their traceback. Warnings of the stack (why a run fell or diverged,
what degraded it) are lines ``safewalk: warning: ...`` on stderr.

An interrupt or SIGTERM unwinds normally, so no output file is left half-written (each is
written to a temporary name and renamed) and temporary files are removed.

The simulation modules are imported lazily inside the commands, so ``scenario`` works without
MuJoCo. Modules: ``common`` (errors, argument types, the lazy simulation imports), ``commands``
(one ``_add_*`` registrar and ``_cmd_*`` handler per subcommand, ``COMMANDS``), ``main`` (the
parser, error lines and exit codes, logging, SIGTERM).
"""

from safewalk.cli.main import main

__all__ = ["main"]

"""Write COMMAND.txt for run folders that lack one (runs started before the trainer wrote it).

The file is derived from the run's own config.json (command line, seed, git commit, date), so
it says nothing that config.json does not:

    .venv/bin/python tools/write_command_files.py results/pointmaze_umaze_sac_s0 ...
"""

import json
import sys
from pathlib import Path

from minisac.runio import write_command_file

for run_dir in map(Path, sys.argv[1:]):
    target = run_dir / "COMMAND.txt"
    if target.exists():
        print(f"{target}: exists, left alone")
        continue
    record = json.loads((run_dir / "config.json").read_text())
    write_command_file(target, record, resumed_at=None)
    print(f"{target}: written from config.json")

#!/usr/bin/env bash
# Compares two sets of runs from scenes.sh: every timeseries.csv column but wall_s, every
# snapshot (.vti), collection (.pvd) and checkpoint byte for byte. Prints one line a scene.
set -uo pipefail
old=$1; new=$2; status=0
for d in "$old"/*/; do
  s=$(basename "$d"); n="$new/$s"
  if [ ! -d "$n" ]; then echo "$s: missing in $new"; status=1; continue; fi
  strip() { python3 - "$1" <<'PY'
import csv, sys
rows = list(csv.reader(open(sys.argv[1])))
k = rows[0].index("wall_s") if "wall_s" in rows[0] else None
for r in rows:
    print(",".join(v for i, v in enumerate(r) if i != k))
PY
  }
  ts=same
  if ! diff -q <(strip "$d/timeseries.csv") <(strip "$n/timeseries.csv") >/dev/null; then ts=DIFFERENT; status=1; fi
  files=0; bad=0
  while IFS= read -r f; do
    files=$((files+1)); rel=${f#"$d"}
    if [ "$(basename "$f")" = checkpoint.bin ]; then
      # Every byte but the run's wall time (bytes 60-67, see src/checkpoint.rs) and the CRC.
      python3 -c 'import sys; a, b = (open(p, "rb").read() for p in sys.argv[1:]); m = lambda x: x[:60] + x[68:-4]; sys.exit(len(a) != len(b) or m(a) != m(b))' "$f" "$n/$rel" \
        || { bad=$((bad+1)); echo "  $s/$rel differs"; }
    else
      cmp -s "$f" "$n/$rel" || { bad=$((bad+1)); echo "  $s/$rel differs"; }
    fi
  done < <(find "$d" -type f \( -name '*.vti' -o -name '*.pvd' -o -name '*.ckpt' -o -name 'checkpoint.bin' \) | sort)
  [ $bad -gt 0 ] && status=1
  rows=$(($(wc -l <"$d/timeseries.csv") - 1))
  echo "$s: timeseries ($rows rows) $ts; $((files-bad)) of $files snapshot/checkpoint files identical"
done
exit $status

#!/usr/bin/env bash
# Usage: scripts/compare-binaries.sh OLD_MACES NEW_MACES (e.g. before and after a refactor).
# Compares `maces check` and one-trial results (timing stripped) of every shipped config
# between two binaries: $1 old, $2 new.
old=$1; new=$2; cd "$(dirname "$0")/.."
mkdir -p "${TMPDIR:-/tmp}/maces-cmp"
for f in experiments/*.toml; do
  n=$(basename $f .toml)
  a=$($old check $f 2>&1 | md5sum); b=$($new check $f 2>&1 | md5sum)
  [ "$a" == "$b" ] && c=same || c=DIFF
  case $n in table-6.4|table-6.4-small|lunarlander|table-6.3|thresholds|ablation-6.1|focused-scaling|focused-volume|table-6.2) echo "$n check:$c (run skipped)"; continue;; esac
  rm -rf ${TMPDIR:-/tmp}/maces-cmp/o ${TMPDIR:-/tmp}/maces-cmp/n
  timeout 120 $old run $f --trials 1 --seed 7 --out ${TMPDIR:-/tmp}/maces-cmp/o --quiet >/dev/null 2>&1; ro=$?
  timeout 120 $new run $f --trials 1 --seed 7 --out ${TMPDIR:-/tmp}/maces-cmp/n --quiet >/dev/null 2>&1; rn=$?
  h() { cat $1/*/*.jsonl 2>/dev/null | python3 -c "
import sys,json
for l in sys.stdin:
    d=json.loads(l); d.pop('wall_s',None); d.pop('sharing_wall_s',None); print(json.dumps(d,sort_keys=True))" | sort | md5sum; }
  ho=$(h ${TMPDIR:-/tmp}/maces-cmp/o); hn=$(h ${TMPDIR:-/tmp}/maces-cmp/n); lines=$(cat ${TMPDIR:-/tmp}/maces-cmp/n/*/*.jsonl 2>/dev/null | wc -l)
  [ "$ho" == "$hn" ] && r=same || r=DIFF
  echo "$n check:$c run:$r (rc $ro/$rn, $lines lines)"
done

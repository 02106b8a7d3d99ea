#!/bin/bash
# Issue 35's behaviour check: 10 seeded episodes per mode and setting, before (602f6bf) and after (HEAD at start).
set -u
OUT=/work/main/runs/behaviour
one() { # tree tag policy decisions scene
  local tree=$1 tag=$2 pol=$3 dec=$4 scene=$5
  local f=$OUT/$tag-$scene-$(basename $pol .pt)-$dec.json
  [ -s $f ] && return
  (cd $tree && PYTHONPATH=$tree python -m cli.main eval --policy $pol --scene $scene --episodes 10 --seed 1000 --decisions $dec --workers 2 --json --no-progress > $f.tmp 2>>$OUT/err.log && mv $f.tmp $f)
  echo "$(date +%T) $f" >> $OUT/log
}
for scene in random close_to_wall; do
  for tree in /work/main/runs/wt_head:after /tmp/cells:before; do
    t=${tree%%:*}; tag=${tree##*:}
    one $t $tag heuristic shipped $scene
    for dec in shipped networks paper; do one $t $tag models/policies/default.pt $dec $scene; done
    one $t $tag models/policies/berscheid.pt shipped $scene
    one $t $tag models/policies/berscheid.pt paper $scene
  done
done
echo "$(date +%T) BEHAVIOUR DONE" >> $OUT/log

#!/bin/bash
# Usage: W=path/to/wavetex scripts/hostile_inputs.sh (needs python3). Prints, per hostile
# capture, the exit code, wall time, peak RSS and the first bytes of the error.
# Wall time and peak RSS of `wavetex capture check` refusing hostile captures.
W=${W:-target/release/wavetex}
W=$(realpath "$W")
T=$(mktemp -d); cd $T
$W synth base --views 6 --size 32 >/dev/null
run() { # name dir args...
  local name=$1; shift
  /usr/bin/time -f "%e s %M KB" -o t.txt $W capture check "$@" >/dev/null 2>err.txt; rc=$?
  echo "$name: rc=$rc $(cat t.txt) :: $(head -c 220 err.txt)"
}
cp -r base a; python3 - <<'P'
import math
n=200000
with open('a/mesh.obj','w') as f:
    for k in range(n):
        a=k/n*2*math.pi; f.write(f"v {0.5*math.cos(a):.6f} {0.5*math.sin(a):.6f} 0\n")
    f.write('f '+' '.join(str(k) for k in range(1,n+1))+'\n')
P
run "200000-vertex face" a
cp -r base b; python3 -c "
import json;d=json.load(open('b/capture.json'));d['views'][0]['camera']['width']=32768;d['views'][0]['camera']['height']=32768;json.dump(d,open('b/capture.json','w'))"
run "32768x32768 view" b
cp -r base c; python3 -c "
import json,copy;d=json.load(open('c/capture.json'));v=d['views'][0];d['views']=[dict(copy.deepcopy(v),name='v%d'%i) for i in range(100000)];json.dump(d,open('c/capture.json','w'))"
run "100000 views" c
cp -r base d; rm d/mesh.obj; ln -s /dev/zero d/mesh.obj
run "mesh -> /dev/zero" d
run "mesh -> /dev/zero, --allow-outside-paths" d --allow-outside-paths
cp -r base e; python3 -c "
import json;d=json.load(open('e/capture.json'));d['views'][1]['camera']['world_to_camera'][0][3]=1e300;json.dump(d,open('e/capture.json','w'))"
run "translation 1e300" e
run "valid capture (baseline)" base
rm -rf $T

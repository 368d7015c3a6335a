#!/bin/bash
# ev.sh PRED GT : mean CD HD NC
${NEXUS:-target/release/nexus} eval $1 $2 --samples 50000 --json | python3 -c "import json,sys; d=json.load(sys.stdin)['mean']; print('cd %.5f hd %.4f ecd %.4f nc %.3f' % (d['cd'],d['hd'],d['ecd'],d['nc']))"

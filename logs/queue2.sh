cd /work/main && . .venv/bin/activate
while ! grep -q "^EXIT" logs/env3_paper.log; do sleep 20; done
python benchmarks/reproduce_papers.py --papers 000 --rows 000-random-td3-visits-pose-route-near 000-random-td3-visits-pose-route
echo EXIT $?

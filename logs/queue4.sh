cd /work/main && . .venv/bin/activate
python benchmarks/reproduce_papers.py --papers 000 --rows 000-random-td3-visits-pose-route-near2 000-random-td3-visits-pose-route
echo EXIT $?

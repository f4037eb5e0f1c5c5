cd /work/main && . .venv/bin/activate
while ! grep -q "^EXIT" logs/visits.log; do sleep 20; done
python benchmarks/reproduce_papers.py --papers 000 --rows 000-paper-env2-ddpg-navjax-reward
echo EXIT $?

# SAC with the paper's settings (Sec. IV-B): every setting at its default. The values and their sources
# are in docs/learning.md ("SAC: settings and their sources"); the results in
# docs/results/paper-reproduction.md (python scripts/reproduce_paper.py trains seeds 0, 1, 2 from this file).
algo: sac

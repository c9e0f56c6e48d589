# How does the opening d_o change the fall, from a narrow U (d_o/L = 0.01,
# near Calkin & March's folded chain) to a wide catenary (d_o/L = 0.9)?
# Does t_fall/t_ff stay above the free-fall value, and where does the support
# tension peak? 12 openings, spaced logarithmically, paper parameters otherwise.
title: fall of the U-folded chain against the opening d_o/L = 0.01 .. 0.9
base: paper_T2.yaml
sweep:
  opening: {start: 0.01512, stop: 1.3608, num: 12, log: true}   # 0.01 L .. 0.9 L, L = 1.512 m

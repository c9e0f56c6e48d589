# Test T2 of Markou et al. (2023), Table 1: opening d_o = 0.045 m, filmed at
# 2000 fps. All other keys take the paper's Table 2 values (docs/model.md, "Parameters").
# What does the model give for the narrowest opening of the experiments?
opening: 0.045
fps: 2000
t_end: 1.0

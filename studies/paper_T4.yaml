# Test T4 of Markou et al. (2023), Table 1: opening d_o = 0.087 m, 2000 fps.
opening: 0.087
fps: 2000
t_end: 1.0

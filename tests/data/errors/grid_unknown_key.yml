mu_theta: [0.2, 0.5]
friction: 3

mu_theta: [0.2

# One network per coefficient: 2 linear inputs -> hidden tanh layers -> 1 linear output.
hidden: [20, 20]          # tanh units per hidden layer; paper (two hidden layers of 20)

# DAgger from the mpc reference (python -m agents.imitate --config agents/configs/dagger-mpc.yaml
# --seed S --out DIR). The budget the 2-core machine allowed for the committed seeds; the
# ImitationSettings defaults (8 copies x 400 steps x 4 rounds) are the intended one.
method: dagger
teacher: mpc
iterations: 3
copies: 4
steps: 200
speed_range: "0.5:1.6"
warmup: 25.0
frame_stack: 4
beta: 0.5
epochs: 30
batch_size: 256
learning_rate: 0.001

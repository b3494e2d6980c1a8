# A first-order plant under a PI controller tracking a step and a sine: the runtime's demo.
name: demo
clock: {period: 5ms, duration: 10s, mode: sim}
record: {topics: ["*"]}
components:
  setpoint:
    type: components.demo:Setpoint
    params: {step: 1.0, t_step: 0.5, amplitude: 0.2, frequency: 0.5}
  plant:
    type: components.demo:FirstOrderPlant
    params: {gain: 2.0, tau: 0.5}
    inputs:
      u: {from: controller/u, delay: 1}     # the feedback edge: one tick of delay
  controller:
    type: components.demo:PIController
    params: {kp: 1.0, ki: 2.0}
    inputs:
      measured: plant/y
      setpoint: setpoint/r

# The task of bench/core.py: a chain of 5 stages with linear process models, an action at
# every stage but the last, quadratic rewards from s1 on. Written out once from the test
# suite's builder (tests/conftest.py, chain_task(0, n_stages=5, action_every=1)), so that the
# benchmark reads data, not the tests; bench/core.py sets the evaluation (sum or ucb).
name: chain
stages:
  s0:
    state:
      s0_0: [-2.0, 2.0]
      s0_1: [-2.0, 2.0]
      s0_2: [-2.0, 2.0]
    action:
      u0: [-1.0, 1.0]
  s1:
    state: {s1_0: null, s1_1: null}
    action:
      u0: [-1.0, 1.0]
    reward:
      plugin: quadratic
      target: {s1_0: 0.6265404784005448, s1_1: 0.8255111545554434}
      weight: {s1_0: 1.2919443963809238, s1_1: 1.513093809771197}
  s2:
    state: {s2_0: null, s2_1: null}
    action:
      u0: [-1.0, 1.0]
    reward:
      plugin: quadratic
      target: {s2_0: 0.34124882938726064, s2_1: 0.2943790231485002}
      weight: {s2_0: 1.307693200666257, s2_1: 0.8906195976713902}
  s3:
    state: {s3_0: null}
    action:
      u0: [-1.0, 1.0]
    reward:
      plugin: quadratic
      target: {s3_0: -0.28440960658185954}
      weight: {s3_0: 1.2287536953135696}
  s4:
    state: {s4_0: null}
    reward:
      plugin: quadratic
      target: {s4_0: -0.5456848129332406}
      weight: {s4_0: 1.3217368604348763}
processes:
- from: [s0]
  to: s1
  model:
    plugin: linear
    A:
    - [-0.42224114148419556, -0.7592528826276315, -0.3739646775224113]
    - [0.02479558760834616, -1.3950184647833006, -0.13127499835952744]
    c: [-1.2459109472530652, -0.7322673547034516]
    B:
    - [-0.5442589828573099]
    - [-0.31630015636915454]
    noise:
    - [0.002256273823942381, 0.0013716476446527666]
    - [0.0013716476446527666, 0.002883743575924829]
- from: [s1]
  to: s2
  model:
    plugin: linear
    A:
    - [-0.44609954961228504, -0.5530352257550516]
    - [-0.2746354954004035, 0.13211707408202963]
    c: [-1.009618183538736, -0.20917557487171307]
    B:
    - [-0.15922500991447772]
    - [0.5408455846858077]
    noise:
    - [0.0011723683012055649, -0.0001864114237011893]
    - [-0.0001864114237011893, 0.0014442915445329629]
- from: [s2]
  to: s3
  model:
    plugin: linear
    A:
    - [0.9083542648434375, 0.8075252542693827]
    c: [0.7813114007004275]
    B:
    - [0.2644556303293035]
    noise:
    - [0.0010985475334864725]
- from: [s3]
  to: s4
  model:
    plugin: linear
    A:
    - [1.080980921919675]
    c: [1.31510376473437]
    B:
    - [0.357380410658956]
    noise:
    - [0.0024600339171202577]
planner: {plugin: random}

# The paper's motion at 70 % of its amplitude (inside the joint ranges; see myofinger.yaml) on MyoSuite's
# motorfinger: the same finger driven by tendon motors (gear 5-20, ctrlrange [-1, 0]: they only pull).
#   fingerexo run configs/examples/motorfinger.yaml
model: ../../../shared/external/myofinger/finger/motorfinger_v0.xml
trajectory:
  joints:
    IFmcp: {amplitude_deg: 21}      # 0->42 deg
    IFpip: {amplitude_deg: 26.25}   # 0->52.5 deg
  coupled:
    IFdip: {source: IFpip, ratio: 0.6667}
exotendons: []

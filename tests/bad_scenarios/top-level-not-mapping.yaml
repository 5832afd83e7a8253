# expect: scenario
# a list at the top level
- name: bad
- model: l-psi

# planner=learned (bapp.env.learned): a policy trained with bapp-train on the learning environment.
policy: ''                 # a policy file written by bapp-train (.npz); '' = the one shipped with bapp (fig3)

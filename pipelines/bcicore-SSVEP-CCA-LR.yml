# bcicore's ssvep-cca-lr as a MOABB pipeline: calibrated: learned spatial filters, filter-bank TD-CCA and Fourier features, one logistic regression per window.
# Written for Kalunga2016 (ssvep-exo: 13/17/21 Hz + rest, 256 Hz, interval [2, 4] s):
# freqs is the frequency of each class in sorted label order ("13", "17", "21", "rest"),
# what MOABB's LabelEncoder hands the pipeline; for the 3-class paradigm drop the 0.0, for
# another dataset give its frequencies (or freqs: null with return_epochs=True,
# mne_labels=True, where the labels name the frequencies). Windows must fit the epochs.
name: bcicore SSVEP CCA-LR

paradigms:
  - SSVEP

citations:
  - https://doi.org/10.1016/j.neucom.2016.01.007

pipeline:
  - name: SSVEPClassifier
    from: bcicore.integrations.moabb
    parameters:
      detector: ssvep-cca-lr
      freqs: [13.0, 17.0, 21.0, 0.0]
      sfreq: 256.0
      params:
        window: [1.0, 1.25, 1.5]
        accumulate: false  # each epoch decided by its last windows, as measured

<?xml version="1.0" encoding="UTF-8"?>
<oem xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" id="CCSDS_OEM_VERS" version="2.0">
  <header>
    <CREATION_DATE>2026-01-01T00:00:00</CREATION_DATE>
    <ORIGINATOR>EXAMPLE-ORIGINATOR</ORIGINATOR>
  </header>
  <body>
    <segment>
      <metadata>
        <OBJECT_NAME>TESTSAT</OBJECT_NAME>
        <OBJECT_ID>2026-001A</OBJECT_ID>
        <CENTER_NAME>EARTH</CENTER_NAME>
        <REF_FRAME>EME2000</REF_FRAME>
        <TIME_SYSTEM>UTC</TIME_SYSTEM>
        <START_TIME>2026-01-01T00:00:00.000</START_TIME>
        <STOP_TIME>2026-01-01T00:02:00.000</STOP_TIME>
        <INTERPOLATION>LAGRANGE</INTERPOLATION>
        <INTERPOLATION_DEGREE>7</INTERPOLATION_DEGREE>
      </metadata>
      <data>
        <COMMENT>The states of sample_oem.txt.</COMMENT>
        <stateVector>
          <EPOCH>2026-01-01T00:00:00.000</EPOCH>
          <X units="km">6778.137</X><Y units="km">0.000</Y><Z units="km">0.000</Z>
          <X_DOT units="km/s">0.000</X_DOT><Y_DOT units="km/s">5.000</Y_DOT><Z_DOT units="km/s">5.800</Z_DOT>
        </stateVector>
        <stateVector>
          <EPOCH>2026-01-01T00:01:00.000</EPOCH>
          <X>6766.000</X><Y>300.000</Y><Z>348.000</Z>
          <X_DOT>-0.400</X_DOT><Y_DOT>4.990</Y_DOT><Z_DOT>5.790</Z_DOT>
        </stateVector>
        <stateVector>
          <EPOCH>2026-01-01T00:02:00.000</EPOCH>
          <X>6730.000</X><Y>598.000</Y><Z>694.000</Z>
          <X_DOT>-0.800</X_DOT><Y_DOT>4.960</Y_DOT><Z_DOT>5.760</Z_DOT>
        </stateVector>
        <covarianceMatrix>
          <EPOCH>2026-01-01T00:00:00.000</EPOCH>
          <COV_REF_FRAME>EME2000</COV_REF_FRAME>
          <CX_X>1.0e-3</CX_X>
        </covarianceMatrix>
      </data>
    </segment>
  </body>
</oem>

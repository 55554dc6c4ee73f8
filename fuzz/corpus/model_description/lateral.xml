<?xml version="1.0" encoding="UTF-8"?>
<!-- The test FMU of lateral_fmu.c; value references are its enum's indices, and a variable's
     index (ModelStructure) is its value reference + 1. -->
<fmiModelDescription fmiVersion="2.0" modelName="bstune_test_lateral"
    guid="{bstune-test-lateral-fmu-1}" numberOfEventIndicators="0"
    description="The lateral error dynamics of a car, linear or with magic-formula tyres">
  <ModelExchange modelIdentifier="bstune_test_lateral" canBeInstantiatedOnlyOncePerProcess="false"
      completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="bstune_test_lateral" canBeInstantiatedOnlyOncePerProcess="false"
      canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="kN"><BaseUnit kg="1" m="1" s="-2" factor="1000"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Angle"><Real quantity="Angle" unit="rad"/></SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="6" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="F_bs" valueReference="0" causality="input" variability="continuous">
      <Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="F_bs_kN" valueReference="1" causality="input" variability="continuous">
      <Real unit="kN" start="0"/></ScalarVariable>
    <ScalarVariable name="delta" valueReference="2" causality="input" variability="continuous">
      <Real declaredType="Angle" start="0"/></ScalarVariable>
    <ScalarVariable name="psi_dot_des" valueReference="3" causality="input" variability="continuous">
      <Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="e1" valueReference="4" causality="output"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="e2" valueReference="5" causality="output"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="e3" valueReference="6" causality="output"><Real declaredType="Angle"/></ScalarVariable>
    <ScalarVariable name="e4" valueReference="7" causality="output"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="vx_out" valueReference="8" causality="output"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="e1_mm" valueReference="9" causality="output"><Real unit="mm"/></ScalarVariable>
    <ScalarVariable name="time_out" valueReference="10" causality="output"><Real unit="s"/></ScalarVariable>
    <ScalarVariable name="m" valueReference="11" causality="parameter" variability="fixed"><Real unit="kg" start="1573"/></ScalarVariable>
    <ScalarVariable name="Iz" valueReference="12" causality="parameter" variability="fixed"><Real unit="kg.m2" start="2873"/></ScalarVariable>
    <ScalarVariable name="lf" valueReference="13" causality="parameter" variability="fixed"><Real unit="m" start="1.1"/></ScalarVariable>
    <ScalarVariable name="lr" valueReference="14" causality="parameter" variability="fixed"><Real unit="m" start="1.58"/></ScalarVariable>
    <ScalarVariable name="tw" valueReference="15" causality="parameter" variability="fixed"><Real unit="m" start="1.55"/></ScalarVariable>
    <ScalarVariable name="Cf" valueReference="16" causality="parameter" variability="fixed"><Real unit="N/rad" start="160000"/></ScalarVariable>
    <ScalarVariable name="Cr" valueReference="17" causality="parameter" variability="fixed"><Real unit="N/rad" start="160000"/></ScalarVariable>
    <ScalarVariable name="vx" valueReference="18" causality="parameter" variability="fixed"><Real unit="m/s" start="22.22222222222222"/></ScalarVariable>
    <ScalarVariable name="mu" valueReference="19" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="linear" valueReference="20" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="21" causality="parameter" variability="fixed"><Real unit="s" start="1e30"/></ScalarVariable>
    <ScalarVariable name="cs_substeps" valueReference="22" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="x[1]" valueReference="23" causality="local" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x[2]" valueReference="24" causality="local" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x[3]" valueReference="25" causality="local" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x[4]" valueReference="26" causality="local" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(x[1])" valueReference="27" causality="local"><Real derivative="24"/></ScalarVariable>
    <ScalarVariable name="der(x[2])" valueReference="28" causality="local"><Real derivative="25"/></ScalarVariable>
    <ScalarVariable name="der(x[3])" valueReference="29" causality="local"><Real derivative="26"/></ScalarVariable>
    <ScalarVariable name="der(x[4])" valueReference="30" causality="local"><Real derivative="27"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5"/><Unknown index="6"/><Unknown index="7"/><Unknown index="8"/>
      <Unknown index="9"/><Unknown index="10"/><Unknown index="11"/>
    </Outputs>
    <Derivatives>
      <Unknown index="28"/><Unknown index="29"/><Unknown index="30"/><Unknown index="31"/>
    </Derivatives>
  </ModelStructure>
</fmiModelDescription>

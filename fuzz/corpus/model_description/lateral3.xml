<?xml version="1.0" encoding="UTF-8"?>
<!-- The FMI 3.0 test FMU of lateral_fmu3.c: the variables of modelDescription.xml.in (the same
     value references) as Float64 elements; a derivative names its state's value reference. -->
<fmiModelDescription fmiVersion="3.0" modelName="bstune_test_lateral"
    instantiationToken="{bstune-test-lateral-fmu-1}"
    description="The lateral error dynamics of a car, linear or with magic-formula tyres">
  <ModelExchange modelIdentifier="bstune_test_lateral3" canBeInstantiatedOnlyOncePerProcess="false"
      needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="bstune_test_lateral3" canBeInstantiatedOnlyOncePerProcess="false"
      canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="kN"><BaseUnit kg="1" m="1" s="-2" factor="1000"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <Float64Type name="Angle" quantity="Angle" unit="rad"/>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="6" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="F_bs" valueReference="0" causality="input" variability="continuous" unit="N" start="0"/>
    <Float64 name="F_bs_kN" valueReference="1" causality="input" variability="continuous" unit="kN" start="0"/>
    <Float64 name="delta" valueReference="2" causality="input" variability="continuous" declaredType="Angle" start="0"/>
    <Float64 name="psi_dot_des" valueReference="3" causality="input" variability="continuous" unit="rad/s" start="0"/>
    <Float64 name="e1" valueReference="4" causality="output" unit="m"/>
    <Float64 name="e2" valueReference="5" causality="output" unit="m/s"/>
    <Float64 name="e3" valueReference="6" causality="output" declaredType="Angle"/>
    <Float64 name="e4" valueReference="7" causality="output" unit="rad/s"/>
    <Float64 name="vx_out" valueReference="8" causality="output" unit="m/s"/>
    <Float64 name="e1_mm" valueReference="9" causality="output" unit="mm"/>
    <Float64 name="time_out" valueReference="10" causality="output" unit="s"/>
    <Float64 name="m" valueReference="11" causality="parameter" variability="fixed" unit="kg" start="1573"/>
    <Float64 name="Iz" valueReference="12" causality="parameter" variability="fixed" unit="kg.m2" start="2873"/>
    <Float64 name="lf" valueReference="13" causality="parameter" variability="fixed" unit="m" start="1.1"/>
    <Float64 name="lr" valueReference="14" causality="parameter" variability="fixed" unit="m" start="1.58"/>
    <Float64 name="tw" valueReference="15" causality="parameter" variability="fixed" unit="m" start="1.55"/>
    <Float64 name="Cf" valueReference="16" causality="parameter" variability="fixed" unit="N/rad" start="160000"/>
    <Float64 name="Cr" valueReference="17" causality="parameter" variability="fixed" unit="N/rad" start="160000"/>
    <Float64 name="vx" valueReference="18" causality="parameter" variability="fixed" unit="m/s" start="22.22222222222222"/>
    <Float64 name="mu" valueReference="19" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="linear" valueReference="20" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="fail_time" valueReference="21" causality="parameter" variability="fixed" unit="s" start="1e30"/>
    <Float64 name="cs_substeps" valueReference="22" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="x[1]" valueReference="23" causality="local" initial="exact" start="0"/>
    <Float64 name="x[2]" valueReference="24" causality="local" initial="exact" start="0"/>
    <Float64 name="x[3]" valueReference="25" causality="local" initial="exact" start="0"/>
    <Float64 name="x[4]" valueReference="26" causality="local" initial="exact" start="0"/>
    <Float64 name="der(x[1])" valueReference="27" causality="local" derivative="23"/>
    <Float64 name="der(x[2])" valueReference="28" causality="local" derivative="24"/>
    <Float64 name="der(x[3])" valueReference="29" causality="local" derivative="25"/>
    <Float64 name="der(x[4])" valueReference="30" causality="local" derivative="26"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4"/><Output valueReference="5"/><Output valueReference="6"/>
    <Output valueReference="7"/><Output valueReference="8"/><Output valueReference="9"/>
    <Output valueReference="10"/>
    <ContinuousStateDerivative valueReference="27"/><ContinuousStateDerivative valueReference="28"/>
    <ContinuousStateDerivative valueReference="29"/><ContinuousStateDerivative valueReference="30"/>
  </ModelStructure>
</fmiModelDescription>
